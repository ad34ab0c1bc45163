"""Programs kept across processes (smcjax._tuning.programs): the saved program computes the
jitted function's bits, a later process loads it instead of tracing, and a damaged or
foreign file is ignored and written again, never trusted."""

import hashlib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._tuning import programs
from smcjax._tuning.cost import evaluate_cost
from smcjax._tuning.tune import tune

ROOT = Path(__file__).resolve().parents[2]
# The leaking tank's loop, shortened to 100 steps, on a robust grid of 2 disturbance kinds.
TANK = sj.load_scenario(ROOT / "examples" / "conical_tank_leak.toml").to_dict()
TANK["simulation"]["t1"] = 100 * TANK["simulation"]["dt"]
TANK["robust"] = {
    "vary": {"R": 0.1, "leak": 0.2},
    "disturbances": [{"kind": "none"}, {"kind": "sine", "amplitude": 0.05, "omega": 0.1}],
}
SCENARIO = sj.scenario_from_dict(TANK)
VECTOR = jnp.asarray([SCENARIO.controller.gains[n] for n in SCENARIO.tuning.names])


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """An empty program folder and an empty in-process table: every call is a new process."""
    monkeypatch.setattr(programs, "program_dir", lambda: tmp_path)
    monkeypatch.setattr(programs, "_programs", {})
    return tmp_path


def new_process(monkeypatch):
    monkeypatch.setattr(programs, "_programs", {})


def evaluated(cost):
    program = programs.cached_program(
        "evaluate-cost", evaluate_cost, (cost, VECTOR), out_structure=jax.tree.structure(0)
    )
    return program, np.asarray(program(cost, VECTOR))


def test_a_second_process_loads_the_program_and_computes_the_same_bits(folder, monkeypatch):
    cost = sj.robust_cost(SCENARIO)
    reference = np.asarray(evaluate_cost(cost, VECTOR))
    first, value = evaluated(cost)
    assert first.source == "traced"
    assert [p.suffix for p in folder.iterdir()] == [".jaxexport"]
    new_process(monkeypatch)
    second, again = evaluated(cost)
    assert second.source == "loaded"
    assert value.tobytes() == reference.tobytes() == again.tobytes()


def test_other_data_share_the_program_another_structure_does_not(folder, monkeypatch):
    evaluated(sj.robust_cost(SCENARIO))
    plant = {**TANK["plant"], "params": {**TANK["plant"]["params"], "leak": 9.0}}
    other = {**TANK, "plant": plant}
    new_process(monkeypatch)
    assert evaluated(sj.robust_cost(sj.scenario_from_dict(other)))[0].source == "loaded"
    # Another reference value is a constant of the program: another structure.
    moved = {**TANK, "reference": {"kind": "constant", "value": 25.0}}
    assert evaluated(sj.robust_cost(sj.scenario_from_dict(moved)))[0].source == "traced"
    assert len(list(folder.iterdir())) == 2


DAMAGE = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 0.999)),
    st.tuples(st.just("flip"), st.floats(0.0, 0.999)),
    st.tuples(st.just("replace"), st.binary(max_size=64)),
)


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(damage=DAMAGE)
def test_a_damaged_file_is_ignored_and_written_again(folder, monkeypatch, damage):
    cost = sj.robust_cost(SCENARIO)
    new_process(monkeypatch)
    _, reference = evaluated(cost)
    (path,) = folder.iterdir()
    content = bytearray(path.read_bytes())
    kind, where = damage
    if kind == "truncate":
        content = content[: int(where * len(content))]
    elif kind == "flip":
        content[int(where * len(content))] ^= 0x5A
    else:
        content = bytearray(where)
    path.write_bytes(bytes(content))
    new_process(monkeypatch)
    program, value = evaluated(cost)
    assert program.source == "traced"  # rebuilt from a fresh trace
    assert value.tobytes() == reference.tobytes()
    new_process(monkeypatch)
    assert evaluated(cost)[0].source == "loaded"  # and written again, whole


def test_a_program_for_other_shapes_is_not_loaded(folder, monkeypatch):
    """A file whose name matches but whose program takes other arguments is a rebuild."""
    cost = sj.robust_cost(SCENARIO)
    evaluated(cost)
    (path,) = folder.iterdir()
    other = jnp.ones(3)
    exported = jax.export.export(jax.jit(lambda x: (x * 2.0,)))(other)
    programs._write(path, exported)
    new_process(monkeypatch)
    assert evaluated(cost)[0].source == "traced"


def test_a_function_in_the_structure_is_never_saved(folder):
    assert programs.structure_text((jax.tree_util.Partial(np.sin), VECTOR)) is None
    program = programs.cached_program(
        "evaluate-cost",
        evaluate_cost,
        (jax.tree_util.Partial(lambda v: jnp.sum(v**2)), VECTOR),
        out_structure=jax.tree.structure(0),
    )
    assert program.source == "jit"
    assert list(folder.iterdir()) == []


def test_a_tune_in_a_second_process_loads_its_programs(folder, monkeypatch):
    """The chunk and the final cost come from the folder, with the same gains, cost and
    history bit for bit; the nominal ISE as ``simulate`` computes it."""
    swarm = dict(particles=8, subswarms=2, iterations=2, checkpoint_every=2, devices=1)
    first = tune(SCENARIO, cost_fn=sj.robust_cost(SCENARIO), **swarm)
    saved = sorted(p.name for p in folder.iterdir())
    assert len(saved) == 2
    new_process(monkeypatch)
    second = tune(SCENARIO, cost_fn=sj.robust_cost(SCENARIO), **swarm)
    assert sorted(p.name for p in folder.iterdir()) == saved
    assert all(p.source == "loaded" for p in programs._programs.values())
    assert (second.gains, second.cost, second.history) == (first.gains, first.cost, first.history)
    system, params, x0, config = sj.build_closed_loop(SCENARIO)
    simulated = sj.simulate(system, first.gains, params, x0, config, save_trace=False)
    ise = programs.nominal_ise(system, first.gains, params, x0, config)
    assert ise == float(simulated.metrics["ise"])


class OwnPlant:
    """A class of this file: outside the versioned packages, keyed by its source file."""


def test_a_class_of_the_user_s_own_file_is_keyed_by_its_source():
    """The printed structure names a class, not its equations: a class from outside smcjax,
    JAX, NumPy and equinox adds its source file's SHA-256 to the key, and one without a
    readable source is never saved."""
    text = programs.code_text((OwnPlant(), VECTOR))
    digest = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    assert f"{OwnPlant.__module__}.OwnPlant {digest}" in text.splitlines()
    made = type("Made", (), {"__module__": "nowhere"})
    assert programs.code_text((made(), VECTOR)) is None
    assert programs.program_key("evaluate-cost", (made(), VECTOR)) is None
