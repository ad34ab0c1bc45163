"""Output feedback in the bridge (``smcjax.bridge.feedback``): the scenario's ``[sensor]`` and
``[estimator]`` in NumPy reproduce the JAX core's sampled loop to 1e-9 when both are fed the
same noise realisation (``smcjax simulate --export-noise``), in ``simulate_sampled`` and in a
``tank run`` on the ideal simulated rig (``--replay-noise``); an ESO that cancels its
disturbance estimate recovers the leak faster than the integral alone; what the bridge
cannot run is refused at load.

The scenario is ``examples/conical_tank_leak.toml`` shortened to 30 s with the leak at 20 s
(the level rises from 10 cm with the pump saturated, settles on 30 cm, then the leak opens).
"""

from __future__ import annotations

import json
import string
import tomllib
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import given, settings
from hypothesis import strategies as st
from tank_helpers import assert_one_error_line, cli, gains_document

import smcjax.bridge.estimators as twin
from smcjax._spec.errors import ConfigError
from smcjax._spec.estimators import EsoParams
from smcjax._spec.noise import read_noise
from smcjax._spec.schema import gains_document as document_of
from smcjax._spec.schema import load_scenario
from smcjax.bridge import (
    BRIDGE_ESTIMATORS,
    LoopEstimator,
    OutputFeedback,
    SensorModel,
    feedback_for,
    load_gains,
    parse_gains,
    simulate_sampled,
)
from smcjax.bridge.tank import affine_terms

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "conical_tank_leak.toml"
T1, LEAK_START = 30.0, 20.0
TOLERANCE = 1e-9
#: Each case: the [estimator] and the [sensor] (measure = ["h"]).
CASES = {
    "eso-compensate": (
        {"kind": "eso", "omega_o": 20.0, "compensate": True},
        {"noise": {"h": 0.01}, "seed": 3},
    ),
    "levant-quantised-delayed": (
        {"kind": "levant", "order": 2, "L": 50.0},
        {"noise": {"h": 0.01}, "quantisation": {"h": 1e-3}, "delay": 2, "seed": 7},
    ),
    "dob-compensate": (
        {"kind": "dob", "bandwidth": 5.0, "compensate": True},
        {"noise": {"h": 0.01}, "seed": 11},
    ),
}


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    return json.dumps(value)


def scenario_text(estimator: dict | None, sensor: dict | None, *, t1=T1, leak_start=LEAK_START):
    """The leak example, shortened, with a [sensor] (of h) and an [estimator] table."""
    text = EXAMPLE.read_text()
    text = text.replace("t1 = 200.0", f"t1 = {t1!r}")
    text = text.replace("leak_start = 100.0", f"leak_start = {leak_start!r}")
    assert f"t1 = {t1!r}" in text and f"leak_start = {leak_start!r}" in text
    tables = ""
    if sensor is not None:
        tables += '\n[sensor]\nmeasure = ["h"]\n'
        tables += "".join(f"{k} = {_toml(v)}\n" for k, v in sensor.items())
    if estimator is not None:
        tables += "\n[estimator]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in estimator.items())
    # Before [tuning], which the example ends with.
    head, tuning = text.split("\n# ISE (2.36)")
    return head + tables + "\n# ISE (2.36)" + tuning


class Core(NamedTuple):
    """The JAX core's run of one case: its CSV trace, the gains file and the noise file."""

    trace: np.ndarray
    gains: Path
    noise: Path
    scenario: object
    estimator_names: tuple


@pytest.fixture(scope="module", params=sorted(CASES))
def core(request, tmp_path_factory) -> Core:
    folder = tmp_path_factory.mktemp(request.param)
    estimator, sensor = CASES[request.param]
    path = folder / "scenario.toml"
    path.write_text(scenario_text(estimator, sensor))
    done = cli(
        "simulate", path, "--out", folder / "trace.csv", "--export-noise", folder / "noise.csv",
        "--quiet",
    )  # fmt: skip
    assert done.code == 0, done.err
    scenario = load_scenario(path)
    gains = folder / "GAINS.json"
    gains.write_text(json.dumps(document_of(scenario, scenario.controller.gains)))
    with open(folder / "trace.csv") as handle:
        header = handle.readline().strip().split(",")
    trace = np.genfromtxt(folder / "trace.csv", delimiter=",", names=True)
    names = tuple(header[header.index("I") + 1 :])
    return Core(trace, gains, folder / "noise.csv", scenario, names)


def _close(got, want, what: str) -> None:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    scale = max(float(np.abs(want).max()), 1.0)
    worst = float(np.abs(got - want).max())
    assert worst <= TOLERANCE * scale, f"{what} differs by {worst:.3g} (scale {scale:.3g})"


@pytest.mark.slow
def test_simulate_sampled_replays_the_cores_loop_under_its_noise(core):
    config = load_gains(core.gains)
    noise = read_noise(core.noise)
    bridge = simulate_sampled(config, noise=noise)
    trace = core.trace
    assert bridge.estimator_names == core.estimator_names
    assert bridge.t.shape == trace["t"].shape
    for name in ("h", "u", "e", "s"):
        _close(getattr(bridge, name), trace[name], name)
    _close(bridge.integral, trace["I"], "I")
    for j, name in enumerate(core.estimator_names):
        _close(bridge.estimator_state[:, j], trace[name], name)
    # The noise is what the loop saw: without it the estimator's state is another.
    quiet = simulate_sampled(config)
    assert np.abs(quiet.estimator_state - bridge.estimator_state).max() > 1e-4
    # The run went through the saturated rise and the leak.
    assert np.any(bridge.u == config.output_limits[1])
    assert config.plant.leak > 0 and config.plant.leak_start < T1


@pytest.mark.slow
def test_the_exported_noise_is_the_realisation_the_run_draws(core):
    import smcjax as sj

    noise = read_noise(core.noise)
    t, values = sj.sensor_noise(core.scenario)
    np.testing.assert_array_equal(np.asarray(noise.values), values)
    np.testing.assert_array_equal(np.asarray(noise.times), t)
    sim = core.scenario.simulation
    assert len(noise) == round(sim.t1 / sim.sample_time) + 1
    assert noise.signals == ("h",)
    assert np.std(values) == pytest.approx(0.01, rel=0.1)
    other = sj.sensor_noise(core.scenario, realisation=1)[1]
    assert np.abs(other - values).max() > 1e-3


@pytest.mark.slow
def test_a_tank_run_with_the_replayed_noise_is_the_cores_loop(core, tmp_path, instant_clock):
    # The ideal rig (no valve lag, transmitter noise or DAQ quantisation), every step at its
    # deadline: the log's level, command and estimator state are the core's at the samples,
    # up to the 4-20 mA round trips and the log's 10 significant digits. The valve's
    # rangeability is raised so that it passes the small inflows the Levant case commands
    # once (0.36 cm^3/s, below the default trim's F_max / 50, which shuts the valve).
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", core.gains, "--valve-tau", "0", "--noise", "0",
        "--daq-bits", "0", "--rangeability", "1e12", "--replay-noise", core.noise,
        "--log", log,
    )  # fmt: skip
    assert done.code == 0, done.err
    assert "estimator" in done.err and "reads the level for the law" in done.err
    run = np.genfromtxt(log, delimiter=",", names=True, dtype=None, encoding="utf-8")[:-1]
    assert set(run["status"]) == {"ok"}
    rows = np.arange(len(run))  # Ts = dt in the example: every row of the trace is a sample
    trace = core.trace
    _close(run["t_planned_s"], trace["t"][rows], "t")
    _close(run["level_cm"], trace["h"][rows], "level")
    _close(run["u_cmd_cm3s"], trace["u"][rows], "u")
    _close(run["integral"], trace["I"][rows], "I")
    for name in core.estimator_names:
        _close(run[name], trace[name][rows], name)


def _leak_config(estimator: dict | None, **sensor):
    text = scenario_text(estimator, None if estimator is None else {**sensor}, t1=140.0)
    text = text.replace("leak_start = 20.0", "leak_start = 100.0")
    data = tomllib.loads(text)
    from smcjax._spec.schema import scenario_from_dict

    scenario = scenario_from_dict(data)
    return parse_gains(document_of(scenario, scenario.controller.gains))


def test_an_eso_that_compensates_recovers_the_level_after_the_leak_faster():
    # docs/tank-bridge.md's figure, on the NumPy loop (equal to the core's, above): after
    # the leak opens at 100 s the integral alone takes tens of seconds to work the offset
    # away (Ki / Kp = 0.04 1/s); the ESO's estimate of the leak, cancelled, within a second.
    alone = simulate_sampled(_leak_config(None))
    eso = simulate_sampled(_leak_config({"kind": "eso", "omega_o": 20.0, "compensate": True}))
    after = alone.t >= 100.0
    ise = [float(np.trapezoid(run.e[after] ** 2, run.t[after])) for run in (alone, eso)]
    assert ise[1] < ise[0] / 20.0, ise
    late = alone.t >= 101.0
    assert np.abs(eso.e[late]).max() < 1e-4 < 5e-3 < np.abs(alone.e[late]).max()
    # The ESO's disturbance estimate is the leak's level rate, -leak sqrt(h) / A(h) at 30 cm.
    config = _leak_config(None)
    F, G = affine_terms(30.0, config.model)
    leak_rate = -config.plant.leak * np.sqrt(30.0) * G
    assert eso.estimator_state[-1, 1] == pytest.approx(leak_rate, rel=1e-3)
    assert F < 0


def test_the_estimators_update_runs_over_the_time_that_passed():
    # A real-time loop that missed deadlines held the command longer: the pending update is
    # the exact hold over that time.
    config = _leak_config({"kind": "eso", "omega_o": 20.0, "compensate": True})
    feedback = feedback_for(config)
    assert feedback is not None and feedback.compensate
    seen = feedback.sense(12.0, 0, elapsed=0.02, restart=True)
    assert seen == 12.0 and feedback.compensation() == 0.0
    feedback.commit(200.0)
    F, G = affine_terms(12.0, config.model)
    z0 = np.array([12.0, 0.0])
    feedback.sense(12.5, 3, elapsed=0.06)
    expected = twin.eso_step(z0, 12.0, F + G * 200.0, EsoParams(omega_o=20.0), 0.06)
    np.testing.assert_array_equal(feedback.state, expected)
    # A restart forgets it: the state is the reading and a zero disturbance.
    feedback.commit(100.0)
    feedback.sense(13.0, 4, elapsed=0.02, restart=True)
    np.testing.assert_array_equal(feedback.state, [13.0, 0.0])


def test_after_a_sensor_fault_the_estimator_restarts_from_the_reading(
    gains_file, tmp_path, instant_clock
):
    document = gains_document(t1=20.0)
    document["scenario"]["sensor"] = {"measure": ["h"]}
    document["scenario"]["estimator"] = {"kind": "eso", "omega_o": 20.0, "compensate": True}
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(document=document), "--fault", "sensor:2@5:6",
        "--log", log,
    )  # fmt: skip
    assert done.code == 0, done.err
    assert "adds none of it" in done.err  # the [sensor] model is the rig's, not the loop's
    run = np.genfromtxt(log, delimiter=",", names=True, dtype=None, encoding="utf-8")
    status = list(run["status"])
    first = status.index("sensor_fault")
    back = first + status[first:].index("ok")
    assert np.isnan(run["h_d0"][first])
    for row in (0, back):
        assert run["h_d0"][row] == run["reading_cm"][row] == run["level_cm"][row]
        assert run["disturbance"][row] == 0.0
    assert run["disturbance"][back - 2 - (back - first)] != 0.0  # it had learnt something


# --- bad input ----------------------------------------------------------------------------

_NAME = st.text(string.ascii_letters + "_", min_size=1, max_size=12)
USER_ESTIMATORS = st.one_of(
    st.builds(lambda m, a: f"{m}:{a}", _NAME, _NAME),
    _NAME.filter(lambda name: name not in BRIDGE_ESTIMATORS),
)


@settings(max_examples=40, deadline=None, database=None)
@given(USER_ESTIMATORS)
def test_an_estimator_the_bridge_cannot_run_is_refused_at_load(kind):
    document = gains_document()
    document["scenario"]["sensor"] = {"measure": ["h"]}
    document["scenario"]["estimator"] = {"kind": kind}
    with pytest.raises(ConfigError) as caught:
        parse_gains(document)
    message = str(caught.value)
    assert "\n" not in message and "cannot run in the tank bridge" in message
    assert message.endswith("valid: none, levant, high_gain, eso, dob")


def test_tank_run_refuses_a_user_estimator_with_one_line(gains_file):
    document = gains_document()
    document["scenario"]["sensor"] = {"measure": ["h"]}
    document["scenario"]["estimator"] = {"kind": "my_observers:Kalman"}
    done = cli("tank", "run", "--gains", gains_file(document=document), "--log", "-")
    assert_one_error_line(
        done, "'my_observers:Kalman'", "valid: none, levant, high_gain, eso, dob"
    )


@pytest.mark.parametrize(
    "case", ["no-sensor", "network", "until-stopped", "too-short", "other-period"]
)
def test_tank_run_refuses_a_replay_it_cannot_do(case, gains_file, tmp_path):
    document = gains_document(t1=10.0)
    if case != "no-sensor":
        document["scenario"]["sensor"] = {"measure": ["h"], "noise": {"h": 0.01}}
    spacing = 0.2 if case == "other-period" else 0.1
    rows = 50 if case == "too-short" else 200
    noise = tmp_path / "noise.csv"
    noise.write_text("k,t,h\n" + "".join(f"{k},{k * spacing!r},0.0\n" for k in range(rows)))
    extra = {
        "network": ["--io", "modbus://127.0.0.1:9"],
        "until-stopped": ["--duration", "inf"],
    }.get(case, [])
    done = cli(
        "tank", "run", "--gains", gains_file(document=document), "--replay-noise", noise,
        "--log", tmp_path / "run.csv", *extra,
    )  # fmt: skip
    fragment = {
        "no-sensor": "[sensor]",
        "network": "--replay-noise",
        "until-stopped": "finite --duration",
        "too-short": "has 50 draws; the run needs 100",
        "other-period": "a draw every 0.2 s",
    }[case]
    assert_one_error_line(done, fragment)
    assert not (tmp_path / "run.csv").exists()


def test_simulate_sampled_refuses_noise_it_cannot_use():
    config = _leak_config({"kind": "eso", "omega_o": 20.0})
    with pytest.raises(ConfigError, match="shape"):
        simulate_sampled(config, t1=1.0, noise=np.zeros((51, 2)))
    with pytest.raises(ConfigError, match="has 10 samples; the run needs 51"):
        simulate_sampled(config, t1=1.0, noise=np.zeros((10, 1)))
    with pytest.raises(ConfigError, match=r"\[sensor\]"):
        simulate_sampled(_leak_config(None), t1=1.0, noise=np.zeros((51, 1)))


def test_the_loop_estimator_is_the_jax_classes_twin_by_name():
    config = _leak_config({"kind": "levant", "order": 3, "L": 10.0})
    assert config.estimator is not None and config.sensor is not None
    from smcjax._spec.registry import PLANTS

    estimator = LoopEstimator.from_spec(config.estimator, config.sensor, PLANTS["conical_tank"])
    assert estimator.state_names == ("h_d0", "h_d1", "h_d2", "h_d3")
    model = SensorModel.from_spec(config.sensor, ("h",))
    assert model.read([1.0], [0.5]).tolist() == [1.0]  # no noise in the [sensor]: none added
    with pytest.raises(ConfigError, match="compensate needs"):
        OutputFeedback(config.model, estimator, compensate=True)


@pytest.mark.parametrize("case", ["no-sensor", "folder", "same-as-out", "same-as-scenario"])
def test_simulate_refuses_an_export_it_cannot_write(case, tmp_path):
    scenario = tmp_path / "scenario.toml"
    sensor = None if case == "no-sensor" else {"noise": {"h": 0.01}}
    scenario.write_text(scenario_text(None if sensor is None else {"kind": "eso"}, sensor))
    out = tmp_path / "trace.csv"
    target = {
        "folder": tmp_path,
        "same-as-out": out,
        "same-as-scenario": scenario,
    }.get(case, tmp_path / "noise.csv")
    done = cli("simulate", scenario, "--out", out, "--export-noise", target, "--quiet")
    fragment = {
        "no-sensor": "--export-noise needs a [sensor] table",
        "folder": "is a folder",
        "same-as-out": "name the same file",
        "same-as-scenario": "would replace the input",
    }[case]
    assert_one_error_line(done, fragment)
    assert not out.exists() and not (tmp_path / "noise.csv").exists()


#: One estimator of each built-in kind on the tank: its [estimator] and the parameter drawn.
LOOP_ESTIMATORS = {
    "levant": ({"kind": "levant", "order": 3}, "L", (1.0, 1e4)),
    "high_gain": ({"kind": "high_gain", "order": 2}, "omega", (1.0, 500.0)),
    "eso": ({"kind": "eso"}, "omega_o", (1.0, 500.0)),
    "dob": ({"kind": "dob"}, "bandwidth", (1.0, 500.0)),
}
_LOOP_PAIRS: dict = {}


def _loop_pair(kind: str):
    """``(twin, jax estimator, its jitted sample_update)`` of a kind, built once."""
    if kind not in _LOOP_PAIRS:
        import jax

        import smcjax as sj
        from smcjax._spec.schema import scenario_from_dict

        text = scenario_text(LOOP_ESTIMATORS[kind][0], {"noise": {"h": 0.01}})
        scenario = scenario_from_dict(tomllib.loads(text))
        estimator = sj.build_closed_loop(scenario)[0].estimator
        feedback = feedback_for(parse_gains(document_of(scenario, scenario.controller.gains)))
        assert feedback is not None and feedback.estimator is not None
        _LOOP_PAIRS[kind] = (feedback.estimator, estimator, jax.jit(estimator.sample_update))
    return _LOOP_PAIRS[kind]


@pytest.mark.parametrize("kind", sorted(LOOP_ESTIMATORS))
@settings(max_examples=15, deadline=None, database=None)
@given(data=st.data())
def test_the_loop_estimator_steps_as_the_jax_class_does(kind, data):
    # One sample of the closed-loop classes (smcjax.estimators) against their NumPy twin, at
    # random states, readings, commands, model inputs, parameters and sample times.
    import dataclasses

    twin_, estimator, update = _loop_pair(kind)
    assert twin_.state_names == estimator.state_names
    name, (lo, hi) = LOOP_ESTIMATORS[kind][1:]
    parameters = {name: data.draw(st.floats(lo, hi))}
    twin_ = dataclasses.replace(twin_, parameters=parameters, _forms={})
    values = normal_floats(-50.0, 50.0)
    y = np.array([data.draw(values)])
    u, known, tau = data.draw(values), data.draw(values), data.draw(st.floats(1e-4, 0.1))
    shape = np.shape(twin_.init_state(y))
    size = int(np.prod(shape))
    state = np.array(data.draw(st.lists(values, min_size=size, max_size=size))).reshape(shape)
    np.testing.assert_array_equal(twin_.init_state(y), estimator.init_state(y, y))
    np.testing.assert_array_equal(
        twin_.estimate(state, y), estimator.estimate(state, y, parameters)
    )
    got = twin_.sample_update(state, y, u, known, tau)
    want = np.asarray(update(state, y, u, known, parameters, tau))
    # The math is held to 1e-12 term by term in test_bridge_estimators.py; here a wrong
    # mapping (signal, input row, model input) would differ at the scale of the values.
    scale = max(float(np.abs(want).max()), float(np.abs(state).max()), abs(known), 1.0)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * scale)
    if kind in ("eso", "dob"):
        want = float(estimator.disturbance(state, y, parameters))
        assert twin_.disturbance(state, y) == pytest.approx(want, rel=1e-12, abs=1e-12)
