"""The disturbance observer in the loop: d^ follows the lumped disturbance as a first-order lag
of its bandwidth, and cancelling it (``compensate``) removes what the law alone leaves; the
estimator's parameters tune with the gains."""

import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import smcjax as sj
from smcjax._spec.schema import gains_document

ROOT = Path(__file__).resolve().parents[2]
VDP = tomllib.loads((ROOT / "examples" / "van_der_pol_tracking.toml").read_text())


def _run(**tables):
    data = copy.deepcopy(VDP)
    data.update(tables)
    scenario = sj.scenario_from_dict(data)
    system, params, x0, config = sj.build_closed_loop(scenario)
    return system, sj.simulate(system, dict(scenario.controller.gains), params, x0, config)


def test_the_disturbance_estimate_lags_the_disturbance_by_its_bandwidth():
    """Exact model, every state measured: d^' = lambda (d - d^) for d = 10 sin t, whose
    steady lag has amplitude 10 lambda / sqrt(lambda^2 + 1) and phase atan(1 / lambda)."""
    lam = 20.0
    system, sol = _run(
        sensor={"measure": ["x1", "x2"]}, estimator={"kind": "dob", "bandwidth": lam}
    )
    ts = np.asarray(sol.ts)
    p, x2 = np.asarray(sol.estimator_state)[:, 0], np.asarray(sol.states)[:, 1]
    d_hat = lam * (p + x2)
    lagged = 10.0 * lam / np.hypot(lam, 1.0) * np.sin(ts - np.arctan(1.0 / lam))
    late = ts > 1.0  # the start's transient, exp(-lam t), gone
    # RK4 of the observer at dt = 0.01 beside a law that switches inside the boundary layer.
    np.testing.assert_allclose(d_hat[late], lagged[late], rtol=0, atol=2e-2)


def test_cancelling_the_estimate_removes_the_error_the_law_leaves():
    """After the start's transient, the steady |e| that d = 10 sin t leaves inside the law's
    boundary layer (2.2e-3 here) falls tenfold (2.0e-4) when the law cancels d^."""

    def steady_error(sol):
        ts, e = np.asarray(sol.ts), np.asarray(sol.e)
        return np.max(np.abs(e[ts > 3.0]))

    _, plain = _run()
    _, compensated = _run(
        sensor={"measure": ["x1", "x2"]}, estimator={"kind": "dob", "compensate": True}
    )
    assert steady_error(compensated) < 0.2 * steady_error(plain)


def test_the_dob_needs_every_state_measured():
    with pytest.raises(sj.ConfigError, match="cannot fill x2 from x1.*estimates no state"):
        _run(sensor={"measure": ["x1"]}, estimator={"kind": "dob"})


def test_estimator_parameters_tune_with_the_gains(tmp_path):
    """A swarm over a gain and the observer's bandwidth: the GAINS document records the
    bandwidth in its scenario's [estimator] and its estimator object, the law's gains apart."""
    data = copy.deepcopy(VDP)
    data["simulation"]["t1"] = 1.0
    data["sensor"] = {"measure": ["x1", "x2"]}
    data["estimator"] = {"kind": "dob", "compensate": True}
    data["tuning"] = {"bounds": {"k": [1.0, 100.0], "estimator.bandwidth": [1.0, 100.0]}}
    scenario = sj.scenario_from_dict(data)
    result = sj.tune(scenario, particles=6, subswarms=1, iterations=2, seed=1)
    assert set(result.gains) >= {"k", "estimator.bandwidth"}
    document = gains_document(scenario, result.gains)
    assert "estimator.bandwidth" not in document["gains"]
    assert document["estimator"] == {"bandwidth": result.gains["estimator.bandwidth"]}
    tuned = document["scenario"]["estimator"]["bandwidth"]
    assert tuned == result.gains["estimator.bandwidth"] and 1.0 <= tuned <= 100.0
    json.dumps(document)  # a plain JSON document
