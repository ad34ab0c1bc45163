"""Refinement with ``[tuning] constraints``: the penalty's gradient leads an infeasible start
into the feasible set, every iterate is judged by Deb's rank key, and the command line says
which constraints hold (exit 5 when the refined gains still violate one)."""

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

import smcjax as sj
from smcjax._spec.schema import gains_document, scenario_from_dict
from smcjax._tuning.constraints import PENALTY_WEIGHT, is_infeasible_key, violations
from smcjax._tuning.cost import PenalisedCost, make_cost, measure_cost
from smcjax._tuning.refine import refine

ROOT = Path(__file__).resolve().parents[2]
STEPS = 12
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"


def constrained(scenario, constraints: dict):
    data = scenario.to_dict()
    data["tuning"]["constraints"] = constraints
    return scenario_from_dict(data, source=scenario.source)


@pytest.fixture(scope="module")
def short_vdp():
    return sj.load_scenario(VDP).replace(t1=1.0)


@pytest.fixture(scope="module")
def start_effort(short_vdp):
    system, params, x0, config = sj.build_closed_loop(short_vdp)
    solution = sj.simulate(system, short_vdp.controller.gains, params, x0, config)
    return float(solution.metrics["effort"])


def test_the_violation_gradient_is_finite_where_an_event_never_occurs():
    """The double ``where``: a NaN settling time (never settled) has a finite violation and
    a zero gradient, not a NaN that would poison the refinement's step."""

    def total(value):
        metrics = {"settling_time": value, "effort": 2.0 * value}
        _, amounts = violations(metrics, ("settling_time", "effort"), jnp.asarray([1.0, 1.0]), 5.0)
        return jnp.sum(amounts**2)

    never = jax.grad(total)(jnp.asarray(jnp.nan))
    assert math.isfinite(float(never))
    assert float(jax.grad(total)(jnp.asarray(3.0))) == pytest.approx(2 * 2 + 2 * 5 * 2)


def test_refinement_walks_an_infeasible_start_into_the_constraints(short_vdp, start_effort):
    """Effort <= 0.8 of the thesis gains': the start violates it by 25 %, the penalised
    gradient reaches the feasible set, and the result is the feasible iterate of least ISE."""
    scenario = constrained(short_vdp, {"effort": 0.8 * start_effort})
    result = refine(scenario, steps=STEPS)
    assert result.start_constraints is not None and result.constraints is not None
    assert not result.start_constraints["feasible"]
    assert result.start_constraints["violation"] == pytest.approx(0.25, rel=1e-12)
    assert result.feasible and result.improved
    entry = result.constraints["constraints"]["effort"]
    assert entry["holds"] and entry["margin"] >= 0
    # The history is the rank key: infeasible first, then feasible costs; the result is the
    # least of the feasible ones, with the objective (not the key) as its cost.
    assert is_infeasible_key(result.history[0])
    feasible = [v for v in result.history if not is_infeasible_key(v)]
    assert feasible and result.final_cost == min(feasible) == result.history[result.best_step]
    document = result.to_json()
    assert document["feasible"] is True and document["cost"] == result.final_cost
    # The penalty the gradient followed: J + mu J_0 sum v^2, J_0 the start's objective.
    vector = jnp.asarray([result.start_gains[n] for n in result.names])
    cost = make_cost(scenario)
    penalised = PenalisedCost(cost, jnp.asarray(PENALTY_WEIGHT * result.start_cost))
    objective, _, amounts = measure_cost(cost, vector)
    assert float(penalised(vector)) == pytest.approx(
        float(objective) + PENALTY_WEIGHT * result.start_cost * float(amounts[0]) ** 2,
        rel=1e-14,
    )


def test_refine_on_the_command_line_reports_the_constraints(
    cli, tmp_path, short_vdp, start_effort
):
    """From a document marked infeasible whose bound no step reaches: the warning on
    reading it, the constraint lines, one infeasible line and exit 5; REFINED.json records
    it (the program of the test above: one constraint on effort, the same steps)."""
    scenario = constrained(short_vdp, {"effort": 0.01 * start_effort})
    gains = tmp_path / "gains.json"
    gains.write_text(
        json.dumps(
            gains_document(
                scenario,
                scenario.controller.gains,
                feasible=False,
                constraints={"feasible": False, "violation": 99.0, "constraints": {}},
            )
        )
    )
    out = tmp_path / "refined.json"
    run = cli("refine", gains, "--steps", STEPS, "--out", out, "--quiet")
    assert run.returncode == 5, run.stderr
    assert "these gains are marked infeasible" in run.stderr
    lines = [line for line in run.stderr.splitlines() if line.startswith("smcjax: infeasible:")]
    assert len(lines) == 1 and "effort" in lines[0]
    assert "constraints: 0 of 1 hold" in run.stdout
    refined = json.loads(out.read_text())
    assert refined["feasible"] is False
    assert refined["constraints"]["constraints"]["effort"]["holds"] is False
