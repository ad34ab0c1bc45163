"""``smcjax.chattering`` (docs/derivations.md, "Chattering prediction"): the issue's
super-twisting case predicted within 20 % of its simulation, a relay behind a single lag
said to have no finite-frequency cycle, the lag and delays the prediction reads from a
scenario, and bad input refused in one line before anything is simulated."""

import json
import math
from unittest import mock

import pytest
from chattering_helpers import RELAY, vdp_dict
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._chattering.predict import cycle_cause, steady_start
from smcjax._spec.errors import ConfigError


def test_super_twisting_behind_a_lag_is_predicted_within_20_percent(super_twisting_result):
    """lam 10, k1 12, k2 20, sign, lag 0.01 s on Van der Pol (d = 10 sin t): the harmonic
    balance of the lagged loop in s gives 264.6 rad/s, the simulated steady state cycles
    within 20 % of it (the equivalent-control terms the balance leaves out, lam + mu (1 - y^2)
    = 13 1/s beside 1/lag = 100 1/s, slow it by about 6 %), and the first-harmonic
    amplitudes of s and u within 25 %."""
    result = super_twisting_result
    predicted, simulated = result.predicted, result.simulated
    assert predicted.limit_cycle and round(predicted.frequency) == 265
    assert simulated.frequency == pytest.approx(predicted.frequency, rel=0.20)
    assert simulated.amplitude_s == pytest.approx(predicted.amplitude_s, rel=0.25)
    assert simulated.amplitude_u == pytest.approx(predicted.amplitude_u, rel=0.25)
    assert result.cause.lag == 0.01 and result.cause.delay == 0.0
    assert result.start == 0.5 and result.window[0][0] == pytest.approx(0.5)
    assert result.notes == ()


def test_the_json_document(super_twisting_result):
    document = json.loads(json.dumps(super_twisting_result.to_dict()))
    for part in ("predicted", "simulated"):
        assert {"frequency", "amplitude_s", "amplitude_u"} <= set(document[part])
    assert document["predicted"]["frequency"] == super_twisting_result.predicted.frequency
    assert document["predicted"]["limit_cycle"] is True
    assert document["lag"] == 0.01 and document["sample_time"] is None


def test_a_relay_behind_a_single_lag_has_no_finite_frequency_cycle(vdp):
    """The prediction says so instead of printing a number; the simulation still chatters
    (at a frequency its step sets)."""
    result = sj.chattering(vdp(RELAY))
    assert not result.predicted.limit_cycle
    assert result.predicted.amplitude_s is None and result.predicted.amplitude_u is None
    assert "no finite-frequency limit cycle" in result.predicted.reason
    assert "single lag" in result.predicted.reason
    assert result.to_dict()["predicted"]["frequency"] is None
    assert result.simulated.frequency is not None


@given(
    sample=st.sampled_from([1, 2, 4, 5, 8, 10, 20]),
    delay=st.integers(0, 3),
    lag=st.one_of(st.none(), st.floats(0.001, 1.0)),
)
@settings(max_examples=30, deadline=None)
def test_what_makes_the_loop_cycle(sample, delay, lag):
    """The hold delays the command by half a sample; the sensor's delay by whole samples (or
    steps in continuous mode)."""
    dt = 0.001
    simulation = {"mode": "sampled", "sample_time": sample * dt} if sample > 1 else {}
    data = vdp_dict(lag=lag, dt=dt, **simulation)
    if delay:
        data["sensor"] = {"measure": ["x1", "x2"], "delay": delay}
    if lag is None and sample == 1 and not delay:
        with pytest.raises(ConfigError):
            cycle_cause(sj.scenario_from_dict(data))
        return
    cause = cycle_cause(sj.scenario_from_dict(data))
    T = sample * dt if sample > 1 else None
    assert cause.lag == lag and cause.sample_time == T
    held = 0.0 if T is None else 0.5 * T
    assert cause.delay == pytest.approx(held + delay * (dt if T is None else T), rel=1e-12)


def bad_scenarios():
    laws = st.sampled_from(
        [
            {"name": "pid", "gains": {"Kp": 60.0, "Ki": 10.0, "Kd": 6.0}},
            {"name": "none", "gains": {}},
            {"name": "terminal", "gains": {"beta": 2.0, "gamma": 1.5, "k": 5.0, "eps": 0.01}},
        ]
    ).map(lambda law: (vdp_dict(law), "no switching loop"))
    uncaused = st.sampled_from([None, {"rate_limit": 500.0}, {"deadband": 0.1}]).map(
        lambda actuator: (
            {**vdp_dict(lag=None), **({"actuator": actuator} if actuator else {})},
            "nothing in the loop",
        )
    )
    estimated = st.just(
        (
            {
                **vdp_dict(),
                "sensor": {"measure": ["x1"]},
                "estimator": {"kind": "levant", "L": 50.0},
            },
            "estimator",
        )
    )
    return st.one_of(laws, uncaused, estimated)


@given(case=bad_scenarios())
@settings(max_examples=20, deadline=None)
def test_bad_scenarios_are_one_line_before_any_rollout(case):
    data, words = case
    refused = AssertionError("simulated before refusing")
    with mock.patch("smcjax._sim.simulate.simulate", side_effect=refused):
        with pytest.raises(ConfigError) as info:
            sj.chattering(sj.scenario_from_dict(data))
    message = str(info.value)
    assert "\n" not in message and words in message


@given(
    start=st.one_of(
        st.floats(max_value=-1e-300),
        st.floats(min_value=1.0),
        st.floats(0.985, 0.999),
        st.just(math.nan),
        st.text(max_size=3),
    )
)
@settings(max_examples=40, deadline=None)
def test_a_bad_steady_window_is_one_line(vdp, start):
    """Outside [0, t1), or fewer than 32 steps before t1."""
    with pytest.raises(ConfigError) as info:
        steady_start(vdp(), start)
    assert "\n" not in str(info.value) and "steady window" in str(info.value)


def test_the_public_names():
    assert sj.chattering.__module__ == "smcjax._chattering.predict"
    assert isinstance(sj.Chattering, type) and isinstance(sj.ChatteringSweep, type)
