"""What XLA computes per step of the tank's swarm (the loop the tuner runs): one cube root
per RK4 stage, the law reading the first stage's, with the parameters as data (compiled once
for any values), and the robust grid's count. Copies of these roots (each RK stage recomputed
inside its consumers, a coefficient of the parameters computed apart in each term) made the
loop 1.4 to 2.4 times slower (benchmarks/results/scenarios.md); this counts the roots in the
compiled loop so that such a copy shows here rather than only in a benchmark."""

import re
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

import smcjax as sj
from smcjax._spec.schema import scenario_from_dict
from smcjax._tuning.robust import robust_cost

ROOT = Path(__file__).resolve().parents[2]
# One level per RK4 stage (docs/derivations.md, "Conical tank"); the law, the record and the
# first stage read the same volume, so XLA computes their level once.
ROOTS_PER_STEP = 4

_HEADER = re.compile(r"^(?:ENTRY )?%?([\w.\-]+) .*\{\s*$")
_CALLEE = re.compile(r"(?:calls|to_apply|body|condition)=%?([\w.\-]+)")


def _loop_body_ops(text: str, opcode: str) -> int:
    """How many ``opcode`` operations the innermost rollout loop's body (with what it calls)
    holds in a compiled HLO module."""
    comps, name = {}, None
    for line in text.splitlines():
        match = _HEADER.match(line)
        if match and name is None:
            name, comps[match.group(1)] = match.group(1), []
        elif name is not None and line.strip() == "}":
            name = None
        elif name is not None:
            comps[name].append(line)
    bodies = [
        b
        for lines in comps.values()
        for line in lines
        for b in re.findall(r"body=%?([\w.\-]+)", line)
    ]

    def closure(root):
        seen, todo = set(), [root]
        while todo:
            comp = todo.pop()
            if comp not in seen and comp in comps:
                seen.add(comp)
                todo += [c for line in comps[comp] for c in _CALLEE.findall(line)]
        return seen

    # The innermost loop: a body whose closure holds no other loop.
    inner = [b for b in bodies if not any(o in closure(b) for o in bodies if o != b)]
    assert len(inner) == 1, inner
    return sum(
        len(re.findall(rf" {opcode}\(", line))
        for comp in closure(inner[0])
        for line in comps[comp]
    )


def _roots_per_step(fn, *args) -> int:
    # Each of smcjax._sim.cube_root.cbrt's roots has one exponent-bits estimate (one left shift).
    return _loop_body_ops(jax.jit(fn).lower(*args).compile().as_text(), "shift-left")


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="XLA:CPU's fusion decisions")
def test_the_tank_swarm_computes_one_root_per_stage_with_its_parameters_as_data():
    scenario = sj.load_scenario(ROOT / "examples" / "conical_tank_leak.toml").replace(t1=2.0)
    cost = sj.make_cost(scenario)
    vectors = jnp.ones((50, len(scenario.tuning.names)))
    assert _roots_per_step(lambda c, v: jax.vmap(c)(v), cost, vectors) == ROOTS_PER_STEP


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="XLA:CPU's fusion decisions")
def test_the_tank_robust_grid_computes_one_root_per_stage():
    """The grid's controller keeps the nominal model: the sensor's level is read back into
    the model's volume, whose level the law takes, one root more than the nominal loop. One
    further copy is left (6 against 5), which this count would show growing."""
    data = sj.load_scenario(ROOT / "examples" / "conical_tank_leak.toml").replace(t1=2.0)
    data = data.to_dict()
    data["robust"] = {"vary": {"R": 0.1, "discharge": 0.1}, "aggregate": "worst"}
    cost = robust_cost(scenario_from_dict(data))
    vectors = jnp.ones((8, 4))
    assert _roots_per_step(lambda c, v: jax.vmap(c)(v), cost, vectors) == ROOTS_PER_STEP + 2
