"""Constrained tuning: Deb's rules as the rank key, the swarm's costs with constraints
(nominal and on a robust grid, worst case) and the Van der Pol specification of issue 24."""

import json
import math
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._spec.schema import scenario_from_dict
from smcjax._tuning.constraints import (
    INFEASIBLE_SCALE,
    is_infeasible_key,
    key_violation,
    rank_key,
)
from smcjax._tuning.cost import evaluate_cost, make_cost, measure_cost
from smcjax._tuning.robust import grid_costs, robust_cost

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
QUICK = settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))


def constrained(scenario, constraints: dict | None, **tables):
    """``scenario`` with these ``[tuning] constraints`` (None: none) and other tables."""
    data = scenario.to_dict()
    if constraints is not None:
        data["tuning"]["constraints"] = constraints
    data.update(tables)
    return scenario_from_dict(data, source=scenario.source)


@pytest.fixture(scope="module")
def short_vdp():
    return sj.load_scenario(VDP).replace(t1=1.0)


COSTS = st.one_of(st.floats(0.0, 1e100), st.just(math.inf), st.just(math.nan))
VIOLATIONS = st.one_of(st.just(0.0), st.floats(1e-12, 1e6))


def deb_better(a, b) -> bool:
    """Deb's rules, written out: is (cost, violation) ``a`` strictly better than ``b``? A
    diverged rollout (a non-finite cost) is worse than everything else."""
    (ca, va), (cb, vb) = a, b
    finite_a, finite_b = math.isfinite(ca), math.isfinite(cb)
    if finite_a != finite_b:
        return finite_a
    if not finite_a:
        return False
    if (va == 0) != (vb == 0):
        return va == 0
    return ca < cb if va == 0 else va < vb


@QUICK
@given(st.tuples(COSTS, VIOLATIONS), st.tuples(COSTS, VIOLATIONS))
def test_the_rank_key_orders_particles_by_debs_rules(a, b):
    key_a, key_b = (float(rank_key(jnp.asarray(c), jnp.asarray(v))) for c, v in (a, b))
    # The swarm maps NaN to +inf (smcjax.optim.base.sanitise_fitness) and keeps the lower.
    key_a, key_b = (k if math.isfinite(k) else math.inf for k in (key_a, key_b))
    va, vb = a[1], b[1]
    relative = abs(va - vb) <= 1e-15 * max(va, vb)
    if not relative:  # two violations within float64's resolution of R (1 + V) may tie
        assert (key_a < key_b) == deb_better(a, b)
    if a[1] > 0 and math.isfinite(a[0]):
        assert is_infeasible_key(key_a)
        assert key_violation(key_a) == pytest.approx(a[1], rel=1e-12, abs=1e-12)


def test_satisfied_constraints_leave_the_cost_bit_for_bit(short_vdp):
    """Bounds that every metric meets: the rank key is the unconstrained cost, exactly."""
    loose = constrained(short_vdp, {"max_abs_u": 1e6, "settling_time": 50.0, "chattering": 1e9})
    vector = jnp.asarray([short_vdp.controller.gains[n] for n in short_vdp.tuning.names])
    plain = float(evaluate_cost(make_cost(short_vdp), vector))
    cost = make_cost(loose)
    assert cost.constrained and not make_cost(short_vdp).constrained
    assert float(evaluate_cost(cost, vector)) == plain
    objective, values, amounts = measure_cost(cost, vector)
    assert float(objective) == plain and not np.any(np.asarray(amounts))
    metrics = sj.simulate(*_loop(short_vdp), save_trace=False).metrics
    assert float(values[0]) == float(metrics["settling_time"])
    assert float(values[1]) == float(metrics["chattering"])
    assert float(values[2]) == float(metrics["max_abs_u"])


def _loop(scenario):
    system, params, x0, config = sj.build_closed_loop(scenario)
    return system, scenario.controller.gains, params, x0, config


def test_on_a_robust_grid_each_constraint_must_hold_on_every_scenario(short_vdp):
    """A bound between the grid's smallest and largest effort is violated (worst case), by
    the largest one's normalised excess; above the largest it holds."""
    robust = {"vary": {"mu": 0.5}, "aggregate": "mean"}
    base = constrained(short_vdp, {"effort": 1e9}, robust=robust)
    names = base.tuning.names
    gains = dict(base.controller.gains, Kp=20.0)
    vector = jnp.asarray([gains[n] for n in names])
    _, values, _ = measure_cost(grid_costs(base, names), vector)
    per_scenario = np.asarray(values)[..., 0].ravel()
    low, high = per_scenario.min(), per_scenario.max()
    assert high > low
    middle = constrained(short_vdp, {"effort": 0.5 * (low + high)}, robust=robust)
    cost = robust_cost(middle)
    objective, worst, amounts = measure_cost(cost, vector)
    assert float(worst[0]) == high
    assert float(amounts[0]) == pytest.approx(high / (0.5 * (low + high)) - 1.0, rel=1e-14)
    key = float(evaluate_cost(cost, vector))
    assert key == float(INFEASIBLE_SCALE * (1.0 + amounts[0]))
    above = robust_cost(constrained(short_vdp, {"effort": 1.01 * high}, robust=robust))
    assert float(evaluate_cost(above, vector)) == float(objective)
    plain = robust_cost(constrained(short_vdp, None, robust=robust))
    assert float(evaluate_cost(plain, vector)) == float(objective)


def test_van_der_pol_meets_its_specification_in_simulate(cli, tmp_path):
    """Issue 24's done-when: the thesis gains settle in 5.1 s and ask for 200; constraints
    settling_time <= 2 and max_abs_u <= 30 are met by the tuned gains, in ``simulate``."""
    text = VDP.read_text().replace(
        "objective = ", "constraints = { settling_time = 2.0, max_abs_u = 30.0 }\nobjective = "
    )
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(text)
    thesis = cli("simulate", scenario, "--out", tmp_path / "thesis.csv", "--json", "--quiet")
    metrics = json.loads(thesis.stdout)
    assert metrics["settling_time"] == pytest.approx(5.1) and metrics["max_abs_u"] == 200.0
    assert metrics["constraints"]["feasible"] is False
    gains = tmp_path / "gains.json"
    run = cli(
        "tune", scenario, "--particles", 10, "--subswarms", 2, "--iterations", 10,
        "--out", gains, "--quiet",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "constraints: 2 of 2 hold" in run.stdout
    document = json.loads(gains.read_text())
    assert document["feasible"] is True
    assert set(document["constraints"]["constraints"]) == {"settling_time", "max_abs_u"}
    check = cli(
        "simulate", scenario, "--gains", gains, "--out", tmp_path / "t.csv", "--json", "--quiet"
    )
    assert check.returncode == 0, check.stderr
    metrics = json.loads(check.stdout)
    assert metrics["settling_time"] <= 2.0 and metrics["max_abs_u"] <= 30.0
    assert metrics["constraints"]["feasible"] is True
    # The document's report is simulate's, value for value.
    for name, entry in document["constraints"]["constraints"].items():
        assert entry["value"] == metrics[name]
    assert document["cost"] == metrics["cost"]


def test_an_unreachable_bound_is_infeasible_exit_5_in_a_process(tmp_path):
    """max_abs_u <= 0.1: one line naming the constraint, the least-violating gains written
    marked infeasible, exit status 5 (one real process: the console entry point's status;
    the swarm of the test above, so its program comes from the persistent cache)."""
    text = VDP.read_text().replace(
        "objective = ", "constraints = { settling_time = 2.0, max_abs_u = 0.1 }\nobjective = "
    )
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(text)
    gains = tmp_path / "gains.json"
    done = subprocess.run(
        [sys.executable, "-m", "smcjax", "tune", str(scenario), "--particles", "10",
         "--subswarms", "2", "--iterations", "10", "--out", str(gains), "--quiet"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 5, done.stderr
    lines = [line for line in done.stderr.splitlines() if "infeasible" in line]
    assert len(lines) == 1 and "max_abs_u" in lines[0] and "> 0.1" in lines[0]
    document = json.loads(gains.read_text())
    assert document["feasible"] is False
    assert document["constraints"]["constraints"]["max_abs_u"]["holds"] is False
    assert document["constraints"]["violation"] > 0
    # The least violating: the swarm's best rank key is that of the written gains.
    assert sorted(document["gains"]) == sorted(sj.load_scenario(VDP).controller.gains)
    best = document["history"][-1]
    assert is_infeasible_key(best)
    assert key_violation(best) == pytest.approx(document["constraints"]["violation"], rel=1e-12)
