"""``[sensor]``, ``[estimator]`` and the estimator's tuning bounds: valid tables round-trip,
estimators fill the states along the plant's derivative chains, and every family of bad input
is one ConfigError line (hypothesis), exit 2 from the command line."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax import ConfigError
from smcjax._spec.schema import scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = tomllib.loads((ROOT / "examples" / "pendulum_stabilisation.toml").read_text())
CART_POLE = tomllib.loads((ROOT / "examples" / "cart_pole_swing_up.toml").read_text())


def _with(base: dict, **tables) -> dict:
    data = copy.deepcopy(base)
    data.update(tables)
    return data


def test_a_sensor_and_an_estimator_round_trip():
    data = _with(
        PENDULUM,
        sensor={"measure": ["theta"], "noise": {"theta": 1e-3}, "seed": 7, "noise_seeds": 8},
        estimator={"kind": "levant", "order": 2, "L": 1e4},
    )
    scenario = scenario_from_dict(data)
    assert scenario.sensor.measure == ("theta",) and scenario.sensor.noise_seeds == 8
    assert scenario.estimator.fill == ((0, 0), (0, 1))  # theta, then omega = theta'
    again = scenario_from_dict(scenario.to_dict())
    assert again.sensor == scenario.sensor and again.estimator == scenario.estimator


def test_the_default_sensor_measures_every_state_exactly():
    scenario = scenario_from_dict(_with(PENDULUM, sensor={}))
    assert scenario.sensor is None  # an empty table: the exact state, as without one
    scenario = scenario_from_dict(_with(PENDULUM, sensor={"noise": {"theta": 1e-3}}))
    assert scenario.sensor.measure == ("theta", "omega") and scenario.estimator is None


def test_estimators_fill_along_the_cart_poles_two_chains():
    sensor = {"measure": ["x", "theta"]}
    levant = scenario_from_dict(_with(CART_POLE, sensor=sensor, estimator={"kind": "levant"}))
    assert levant.estimator.fill == ((0, 0), (0, 1), (1, 0), (1, 1))
    with pytest.raises(ConfigError, match="cannot fill v from x, theta"):
        scenario_from_dict(_with(CART_POLE, sensor=sensor, estimator={"kind": "eso"}))
    full = {"measure": ["x", "v", "theta"]}
    eso = scenario_from_dict(_with(CART_POLE, sensor=full, estimator={"kind": "eso"}))
    assert eso.estimator.fill == ((0, 0), (1, 0), (2, 0), (2, 1))  # omega from the output's


def test_estimator_parameters_are_tunable():
    data = _with(
        PENDULUM,
        sensor={"measure": ["theta"]},
        estimator={"kind": "levant", "L": 100.0},
    )
    data["tuning"]["bounds"]["estimator.L"] = [10.0, 1e5]
    scenario = scenario_from_dict(data)
    assert scenario.tuning.bounds["estimator.L"] == (10.0, 1e5)
    tuned = scenario.replace(gains={"Kp": 50.0, "estimator.L": 2000.0})
    assert tuned.estimator.parameters == {"L": 2000.0}
    assert tuned.controller.gains["Kp"] == 50.0 and "estimator.L" not in tuned.controller.gains


BAD_VALUES = st.one_of(
    st.text(max_size=6),
    st.booleans(),
    st.none(),
    st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not 0 <= v < 1e100),
    st.integers(min_value=-(10**30), max_value=-1),
    st.lists(st.integers(), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _bad_sensor_tables():
    names = st.one_of(st.just("theta"), st.just("omega"), st.text(max_size=6))
    return st.one_of(
        st.fixed_dictionaries({"measure": st.one_of(BAD_VALUES, st.just([]))}),
        st.fixed_dictionaries({"measure": st.lists(names, min_size=1, max_size=3)}).filter(
            lambda t: (
                not set(t["measure"]) <= {"theta", "omega"}
                or len(set(t["measure"])) != len(t["measure"])
            )
        ),
        st.fixed_dictionaries({"noise": st.fixed_dictionaries({"theta": BAD_VALUES})}),
        st.fixed_dictionaries({"noise": st.fixed_dictionaries({"x": st.floats(0, 1)})}),
        st.fixed_dictionaries({"quantisation": st.fixed_dictionaries({"omega": BAD_VALUES})}),
        st.fixed_dictionaries(
            {"delay": st.one_of(BAD_VALUES, st.integers(3000, 10**20), st.floats(0.5, 2.5))}
        ),
        st.fixed_dictionaries({"seed": st.one_of(BAD_VALUES, st.integers(2**32, 2**80))}),
        st.fixed_dictionaries(
            {"noise_seeds": st.one_of(BAD_VALUES, st.just(0), st.integers(1025, 10**9))}
        ),
        st.dictionaries(
            st.text(min_size=1, max_size=8).filter(
                lambda k: (
                    k not in ("measure", "noise", "quantisation", "delay", "seed", "noise_seeds")
                )
            ),
            st.integers(0, 3),
            min_size=1,
            max_size=2,
        ),
    )


def _bad_estimator_tables():
    return st.one_of(
        st.fixed_dictionaries({"kind": st.one_of(st.text(max_size=8), st.integers())}).filter(
            lambda t: t["kind"] not in ("none", "levant", "high_gain", "eso")
        ),
        st.fixed_dictionaries(
            {"kind": st.just("levant"), "order": st.one_of(BAD_VALUES, st.integers(6, 10**6))}
        ),
        st.fixed_dictionaries({"kind": st.just("levant"), "L": BAD_VALUES}),
        st.fixed_dictionaries({"kind": st.just("high_gain"), "omega": BAD_VALUES}),
        st.fixed_dictionaries({"kind": st.just("eso"), "compensate": st.integers()}),
        st.fixed_dictionaries({"kind": st.just("eso"), "order": st.integers(1, 3)}),
        st.fixed_dictionaries({"kind": st.just("none"), "L": st.floats(1, 2)}),
    )


@given(table=_bad_sensor_tables())
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_bad_sensor_tables_are_one_line(table):
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(_with(PENDULUM, sensor=table))
    assert "\n" not in str(info.value)


@given(table=_bad_estimator_tables())
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_bad_estimator_tables_are_one_line(table):
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(_with(PENDULUM, sensor={"measure": ["theta"]}, estimator=table))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ({"estimator": {"kind": "levant"}}, r"needs a \[sensor\] table"),
        ({"sensor": {"measure": ["theta"]}}, "omega is not measured"),
        ({"sensor": {"measure": ["theta"]}, "estimator": {"kind": "eso"}, "tuning": None}, None),
    ],
)
def test_combinations_that_cannot_work_are_refused(tables, message):
    data = _with(PENDULUM, **{k: v for k, v in tables.items() if v is not None})
    if message is None:  # an estimator bound naming a parameter the estimator lacks
        data["tuning"]["bounds"]["estimator.L"] = [1.0, 10.0]
        message = "valid: estimator.omega_o"
    with pytest.raises(ConfigError, match=message):
        scenario_from_dict(data)


def test_the_cli_refuses_a_bad_sensor_with_one_line(cli, tmp_path):
    import tomli_w

    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(_with(PENDULUM, sensor={"measure": ["phi"]})))
    run = cli("check", path)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "sensor.measure names phi" in run.stderr
