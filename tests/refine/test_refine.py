"""``smcjax.refine``: it improves tuned gains, never returns worse ones, keeps the bounds,
and judges a sign-switching law by its real cost while following a smooth surrogate.

The cost-function tests use analytic costs (``cost_fn``), which compile in milliseconds; the
closed-loop ones use the thesis's Van der Pol scenario on a 1 s horizon.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._tuning.cost import make_cost
from smcjax._tuning.refine import refine, surrogate_scenario

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
# The thesis's Van der Pol gains, detuned: a weaker surface and reaching law.
PERTURBED = {"Kp": 40.0, "Ki": 3.0, "Kd": 1.6, "k": 12.0, "ksc": 4.0}


@pytest.fixture(scope="module")
def short_vdp():
    return sj.load_scenario(VDP).replace(t1=1.0)


def _cost(scenario, gains) -> float:
    """The scenario's cost of ``gains``, from a jitted single rollout."""
    scenario = scenario.replace(gains=gains)
    vector = jnp.asarray([gains[n] for n in scenario.tuning.names])
    return float(jax.jit(make_cost(scenario))(vector))


def _within_bounds(scenario, gains):
    return all(lo <= gains[n] <= hi for n, (lo, hi) in scenario.tuning.bounds.items())


def test_refinement_reduces_the_cost_of_perturbed_thesis_gains(short_vdp):
    result = refine(short_vdp, PERTURBED, steps=40)
    assert result.surrogate is None
    assert result.start_cost == pytest.approx(_cost(short_vdp, PERTURBED), rel=1e-13)
    assert result.final_cost < 0.7 * result.start_cost
    assert _within_bounds(short_vdp, result.gains)
    # The reported cost is the refined gains' own, re-evaluated from the scenario.
    assert _cost(short_vdp, result.gains) == pytest.approx(result.final_cost, rel=1e-13)
    assert len(result.history) == 41
    assert result.history[0] == pytest.approx(result.start_cost, rel=1e-9)
    assert result.final_cost == pytest.approx(min(result.history), rel=1e-9)
    assert result.grad_norm > 0
    doc = result.to_json()
    assert doc["schema"] == "smcjax.gains/1" and doc["gains"] == result.gains
    assert doc["scenario"]["controller"]["gains"] == result.gains
    assert set(doc["refinement"]) >= {"start_cost", "final_cost", "steps", "grad_norm", "history"}
    assert doc["cost"] == result.final_cost


def test_never_worse_than_the_start():
    """Following a gradient that points uphill makes every step worse: the start is kept."""
    scenario = sj.scenario_from_dict(
        {
            "plant": {"name": "van_der_pol"},
            "controller": {"name": "pid", "gains": {"Kp": 10.0, "Ki": 1.0, "Kd": 1.0}},
            "simulation": {"t1": 0.1, "dt": 0.01},
            "tuning": {"bounds": {"Kp": [1.0, 100.0], "Ki": [0.1, 10.0]}, "log_scale": ["Kp"]},
        }
    )
    target = jnp.asarray([20.0, 2.0])

    def cost(vector):
        return 1.0 + jnp.sum(jnp.log(vector / target) ** 2)

    result = refine(scenario, steps=15, cost_fn=cost, surrogate_fn=lambda v: -cost(v))
    assert not result.improved
    assert result.gains == scenario.controller.gains
    assert result.final_cost == result.start_cost == float(cost(jnp.asarray([10.0, 1.0])))
    assert result.best_step == 0
    assert all(value > result.start_cost for value in result.history[1:])


def test_bounds_hold_when_the_optimum_lies_outside_them():
    """The cost pulls Kp far above its bound and Ki below its (log-scale) bound."""
    scenario = sj.scenario_from_dict(
        {
            "plant": {"name": "van_der_pol"},
            "controller": {"name": "pid", "gains": {"Kp": 10.0, "Ki": 1.0, "Kd": 1.0}},
            "simulation": {"t1": 0.1, "dt": 0.01},
            "tuning": {"bounds": {"Kp": [1.0, 100.0], "Ki": [0.1, 10.0]}, "log_scale": ["Ki"]},
        }
    )

    def cost(vector):
        return jnp.sum(jnp.log(vector / jnp.asarray([1e4, 1e-4])) ** 2)

    for optimizer in ("adam", "lbfgs"):
        result = refine(scenario, steps=300, optimizer=optimizer, cost_fn=cost)
        assert result.improved and _within_bounds(scenario, result.gains), optimizer
        assert result.gains["Kp"] > 95.0 and result.gains["Ki"] < 0.15, optimizer
        assert result.gains["Kd"] == 1.0  # not tuned


def test_a_step_into_divergence_is_rejected():
    """Above Kp = 50 the 'rollout diverges' (infinite cost); the optimum sits at its edge."""
    scenario = sj.scenario_from_dict(
        {
            "plant": {"name": "van_der_pol"},
            "controller": {"name": "pid", "gains": {"Kp": 10.0, "Ki": 1.0, "Kd": 1.0}},
            "simulation": {"t1": 0.1, "dt": 0.01},
            "tuning": {"bounds": {"Kp": [1.0, 100.0]}},
        }
    )

    def cost(vector):
        return jnp.where(vector[0] > 50.0, jnp.inf, (vector[0] - 80.0) ** 2)

    result = refine(scenario, steps=200, lr=0.5, cost_fn=cost)
    assert np.isinf(result.history).any()
    assert 40.0 < result.gains["Kp"] <= 50.0
    assert np.isfinite(result.final_cost) and result.improved


def test_sign_switching_follows_the_tanh_surrogate_and_reports_the_real_cost(short_vdp):
    data = short_vdp.to_dict()
    data["controller"]["switching"] = "sign"
    sign = sj.scenario_from_dict(data)
    smooth = surrogate_scenario(sign)
    assert smooth.controller.switching == "tanh"
    assert smooth.controller.boundary == sign.controller.boundary
    assert surrogate_scenario(short_vdp) is None

    result = refine(sign, PERTURBED, steps=25)
    assert result.surrogate == {"switching": "tanh", "boundary": sign.controller.boundary}
    assert result.start_cost == pytest.approx(_cost(sign, PERTURBED), rel=1e-13)
    assert result.final_cost < result.start_cost
    assert result.final_cost == pytest.approx(_cost(sign, result.gains), rel=1e-13)
    assert _cost(smooth, result.gains) != pytest.approx(result.final_cost, rel=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"optimizer": "newton"}, "unknown optimizer 'newton'; valid: adam, adamw"),
        ({"steps": 0}, "steps must be a whole number >= 1"),
        ({"lr": 0.0}, "learning rate must be a positive number"),
        ({"lr": -1.0}, "learning rate must be a positive number"),
        ({"clip_norm": 0.0}, "clip norm must be a positive number"),
        ({"gradient": "sideways"}, "unknown gradient mode 'sideways'; valid: forward, reverse"),
        ({"gains": {"Kp": 500.0}}, r"start gain Kp = 500 lies outside its \[tuning\] bounds"),
        ({"gains": {"lam": 1.0}}, "'lam' is not a gain of controller 'pid_smc'"),
    ],
)
def test_bad_settings_are_one_line_errors(short_vdp, kwargs, message):
    with pytest.raises(sj.ConfigError, match=message) as info:
        refine(short_vdp, **kwargs)
    assert "\n" not in str(info.value)


def test_a_document_of_another_schema_is_refused():
    with pytest.raises(sj.ConfigError, match="schema 'smcjax.gains/1', got 'other/2'"):
        refine({"schema": "other/2", "gains": {"Kp": 1.0}})
    with pytest.raises(sj.ConfigError, match="has no 'scenario'"):
        refine({"schema": "smcjax.gains/1", "gains": {"Kp": 1.0}})


def test_a_refinement_in_pieces_is_the_whole_one_bit_for_bit(monkeypatch):
    """With progress, a long refinement runs as pieces of the whole run's program: the
    gains, costs, history and gradient norm equal the whole run's exactly; progress counts
    the iterates up to steps + 1 (20: four pieces of 5). A cheap closed loop (the PID on
    Van der Pol, 50 steps) keeps the two compilations short."""
    from smooth_cases import smooth_scenario

    import smcjax._tuning.refine as refine_module

    monkeypatch.setattr(refine_module, "PROGRESS_MIN_WORK", 1)
    monkeypatch.setattr(refine_module, "PROGRESS_PIECES", 4)
    scenario = smooth_scenario("pid")
    start = {"Kp": 3.0, "Ki": 6.0, "Kd": 0.3}
    whole = refine(scenario, start, steps=19)
    reported = []
    pieces = refine(scenario, start, steps=19, progress=lambda *a: reported.append(a))
    assert reported == [(5, 20), (10, 20), (15, 20), (20, 20)]
    assert whole.improved
    for field in ("gains", "start_cost", "final_cost", "history", "grad_norm", "best_step"):
        assert getattr(pieces, field) == getattr(whole, field), field


def test_a_short_refinement_runs_whole_and_reports_once(short_vdp):
    """Below the work threshold the refinement is one program: progress hears only the end."""
    reported = []
    refine(short_vdp, PERTURBED, steps=40, progress=lambda *a: reported.append(a))
    assert reported == [(41, 41)]
