"""Parity: the NumPy bridge reproduces the JAX core's sampled-mode simulation.

With an ideal sensor and valve and no noise, the bridge's PI-SMC law driving the bridge's
tank model must give the level of ``smcjax simulate SCENARIO.toml --mode sampled`` within
1e-6 relative at every sample instant, for the same scenario and gains (read by the bridge
from a GAINS.json whose ``scenario`` is that scenario as a dict).

The cases run through every branch of the law: the pump saturated high at the start (the
anti-windup freezes I), a step down that saturates it low (u_raw < 0), the leak that opens
mid-run (an unknown disturbance to the law) and each boundary-layer switching function. The
gains keep the sampled loop contracting (k Ts < 1); with the thesis's k = 35 at Ts = 0.1 s,
s_{k+1} ~ (1 - k Ts) s_k = -2.5 s_k and the loop chatters between the pump's limits, where
two correct float64 implementations separate from rounding alone (the difference grows by
~2.5 per sample), so no tolerance would be meaningful there.

The summary of ``tank run`` reports an ISE and a TV(u) (:class:`TrackingMetrics`); fed the
core's own trace, they give the core's ``ise`` and ``chattering``: one definition.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from tank_helpers import gains_document

from smcjax.bridge import TrackingMetrics, load_gains, simulate_sampled

CASES = {
    "constant-sat": dict(
        gains={"Kp": 105.0, "Ki": 4.2, "k": 5.0, "ksc": 1.5},
        reference={"kind": "constant", "value": 30.0},
        params={},
        switching="sat",
        t1=120.0,
    ),
    "step-leak-tanh": dict(
        gains={"Kp": 10.0, "Ki": 2.0, "k": 5.0, "ksc": 1.5},
        # The step and the leak fall between sample instants and between RK4 stages, so that
        # both implementations see them at the same step whatever their rounding of k*Ts.
        reference={"kind": "step", "initial": 30.0, "final": 15.0, "time": 60.05},
        params={"leak": 8.0, "leak_start": 30.003},
        switching="tanh",
        t1=120.0,
    ),
}


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, int | float):
        return repr(float(value))
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(value)


def scenario_toml(scenario: dict) -> str:
    """The scenario dict as the TOML ``smcjax simulate`` reads (None values left out)."""
    lines = []
    for table in ("plant", "controller", "reference", "disturbance", "simulation"):
        lines.append(f"[{table}]")
        for key, value in scenario[table].items():
            if value is None or (key == "scale" and not value):
                continue
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def core_run(cli, folder, document):
    """``smcjax simulate --mode sampled`` of ``document``'s scenario (in-process, conftest's
    ``cli``), the trace in ``folder``; returns the trace and the metrics it printed."""
    (folder / "scenario.toml").write_text(scenario_toml(document["scenario"]))
    (folder / "GAINS.json").write_text(json.dumps(document))
    done = cli(
        "simulate", folder / "scenario.toml", "--mode", "sampled", "--out", folder / "trace.csv",
        "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    trace = np.genfromtxt(folder / "trace.csv", delimiter=",", names=True)
    return trace, json.loads(done.stdout)


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_bridge_matches_core_sampled_simulation(case, cli, tmp_path):
    document = gains_document(**CASES[case])
    core, core_metrics = core_run(cli, tmp_path, document)
    scenario = document["scenario"]

    bridge = simulate_sampled(load_gains(tmp_path / "GAINS.json"))
    assert core["t"].shape == bridge.t.shape, "the trace has one row per dt step, 0..t1"
    np.testing.assert_allclose(core["t"], bridge.t, rtol=0, atol=1e-9)
    assert core["h"][0] == pytest.approx(scenario["simulation"]["x0"][0]), "x0 is the level"

    rows = bridge.sample_rows
    level_error = np.abs(bridge.h[rows] - core["h"][rows]) / np.maximum(
        np.abs(core["h"][rows]), 1e-9
    )
    worst = int(np.argmax(level_error))
    assert level_error[worst] <= 1e-6, (
        f"level differs by {level_error[worst]:.3g} (relative) at t = {bridge.t[rows][worst]} s"
    )
    # The held inflow and the sliding variable at the samples follow from the same numbers.
    np.testing.assert_allclose(bridge.u[rows], core["u"][rows], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(bridge.s[rows], core["s"][rows], rtol=1e-6, atol=1e-6)

    # The run exercised what it is meant to: both pump limits and, for the step case, the leak.
    u_max = scenario["plant"]["params"]["F_in_max"]
    assert np.any(bridge.u[rows] == u_max)
    if case == "step-leak-tanh":
        assert np.any(bridge.u[rows] == 0.0)

    # The bridge's ISE and TV(u) on the core's grid and trace are the core's metrics.
    tracking = TrackingMetrics()
    for t, e, u in zip(core["t"], core["e"], core["u"], strict=True):
        tracking.add_error(t, e)
        tracking.add_command(u)
    assert tracking.ise == pytest.approx(core_metrics["ise"], rel=1e-12)
    assert tracking.tv_u == pytest.approx(core_metrics["chattering"], rel=1e-12)
    assert tracking.ise_time == pytest.approx(scenario["simulation"]["t1"], rel=1e-12)
