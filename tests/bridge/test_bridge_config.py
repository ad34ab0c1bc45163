"""The bridge's configuration: one source for each default and one check for each value.

The checks that ``tank run`` relies on live in the bridge (:class:`LoopConfig`,
:class:`ProcessConfig`, :func:`with_leak`, :class:`PiSmcLaw`, :func:`open_io`), so that the
Python API refuses what the command line refuses; the defaults the bridge shares with the
core (the reference, the law's settings) are the core schema's. :class:`TrackingMetrics` is
held to its definitions.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tank_helpers import gains_document

from smcjax._spec.errors import ConfigError
from smcjax._spec.registry import CONTROLLERS
from smcjax._spec.schema import REFERENCE_FIELDS, ControllerSpec
from smcjax.bridge import (
    EqualPercentageValve,
    Fault,
    LoopConfig,
    PiSmcGains,
    PiSmcLaw,
    PiSmcSettings,
    ProcessConfig,
    Reference,
    TankParams,
    TrackingMetrics,
    parse_fault,
    parse_gains,
    process_config_for,
    with_leak,
)

RIG = TankParams(F_in_max=416.6667)


# ------------------------------------------------------------------------ one source each
def test_the_reference_defaults_are_the_schema_s():
    for kind, fields in REFERENCE_FIELDS.items():
        if kind == "sine":
            continue  # the bridge refuses a sine reference
        reference = Reference(kind=kind)
        assert {name: getattr(reference, name) for name in fields} == fields
    # A hand-written step without a final value reads as the core reads it.
    document = gains_document(reference={"kind": "step", "initial": 20.0, "time": 5.0})
    assert parse_gains(document).reference == Reference(kind="step", initial=20.0, time=5.0)


def test_the_law_settings_defaults_are_the_core_s():
    core = ControllerSpec(name="pi_smc", gains={})
    bridge = PiSmcSettings()
    for item in dataclasses.fields(PiSmcSettings):
        assert getattr(bridge, item.name) == getattr(core, item.name)


def test_the_gain_names_are_the_registry_s():
    names = tuple(item.name for item in dataclasses.fields(PiSmcGains))
    assert names == tuple(CONTROLLERS["pi_smc"].gain_names)


# ------------------------------------------------------------------------- the checks
LOOP_REFUSALS = {
    "period 0": (dict(period=0.0), "--period"),
    "period inf": (dict(period=math.inf), "--period"),
    "duration -1": (dict(duration=-1.0), "--duration"),
    "duration nan": (dict(duration=math.nan), "--duration"),
    "lost_after inf": (dict(lost_after=math.inf), "--lost-after"),
    "lost_after -1": (dict(lost_after=-1.0), "--lost-after"),
    "max_backoff 0": (dict(max_backoff=0.0), "max_backoff"),
    "start": (dict(start="warm"), "valid: auto, bumpless, cold"),
    "rangeability 1": (dict(rangeability=1.0), "--rangeability"),
    "rangeability nan": (dict(rangeability=math.nan), "--rangeability"),
    "high above high-high": (dict(high_cm=60.0, high_high_cm=50.0), "high-high limit"),
    "max_overruns 0": (dict(max_overruns=0), "max_overruns"),
}


@pytest.mark.parametrize("case", sorted(LOOP_REFUSALS))
def test_loop_config_refuses_bad_values_in_one_line(case):
    kwargs, fragment = LOOP_REFUSALS[case]
    with pytest.raises(ConfigError, match=re.escape(fragment)) as caught:
        LoopConfig(**kwargs)
    assert "\n" not in str(caught.value)


def test_an_infinite_duration_runs_until_stopped():
    assert LoopConfig(duration=math.inf).duration is None


@pytest.mark.parametrize(
    ("high", "high_high"), [(0.0, 95.0), (95.0, 95.0), (90.0, 100.5), (math.nan, 95.0)]
)
def test_the_interlock_percentages_need_0_high_high_high_100(high, high_high):
    with pytest.raises(ConfigError, match=r"0 < high < high-high <= 100"):
        LoopConfig.for_plant(RIG, high_pct=high, high_high_pct=high_high)
    config = LoopConfig.for_plant(RIG, high_pct=50.0, high_high_pct=100.0)
    assert (config.high_cm, config.high_high_cm) == (0.5 * RIG.H, RIG.H)


PROCESS_REFUSALS = {
    "level0 above H": (dict(level0=70.5), "--level0"),
    "level0 nan": (dict(level0=math.nan), "--level0"),
    "dt 0": (dict(dt=0.0), "dt"),
    "noise -1": (dict(sensor_noise_ma=-1.0), "--noise"),
    "valve_tau inf": (dict(valve_tau=math.inf), "--valve-tau"),
    "rangeability 0.5": (dict(rangeability=0.5), "--rangeability"),
    "valve0 3 mA": (dict(initial_valve_ma=3.0), "--valve0"),
    "valve0 21 mA": (dict(initial_valve_ma=21.0), "--valve0"),
}


@pytest.mark.parametrize("case", sorted(PROCESS_REFUSALS))
def test_process_config_refuses_bad_values_in_one_line(case):
    kwargs, fragment = PROCESS_REFUSALS[case]
    with pytest.raises(ConfigError, match=re.escape(fragment)) as caught:
        ProcessConfig(plant=RIG, **kwargs)
    assert "\n" not in str(caught.value)


def test_one_rangeability_check_for_the_valve_the_loop_and_the_rig():
    messages = []
    for make in (
        lambda: EqualPercentageValve(100.0, 1.0),
        lambda: LoopConfig(rangeability=1.0),
        lambda: ProcessConfig(rangeability=1.0),
    ):
        with pytest.raises(ConfigError) as caught:
            make()
        messages.append(str(caught.value))
    assert len(set(messages)) == 1


def test_process_config_for_takes_the_defaults_for_options_not_given():
    assert process_config_for(RIG, level0=10.0) == ProcessConfig(plant=RIG, level0=10.0)
    rig = process_config_for(RIG, level0=10.0, daq_bits=0, sensor_noise_ma=None, seed=7)
    assert rig.daq_input.bits == rig.daq_output.bits == 0 and rig.seed == 7
    assert rig.sensor_noise_ma == ProcessConfig().sensor_noise_ma


def test_the_leak_rule():
    # No coefficient: the plant's own leak, else 0.2 discharge; no start: the plant's.
    assert with_leak(RIG, start=30.0) == dataclasses.replace(
        RIG, leak=0.2 * RIG.discharge, leak_start=30.0
    )
    leaky = dataclasses.replace(RIG, leak=3.0, leak_start=12.0)
    assert with_leak(leaky) == leaky
    assert with_leak(leaky, coefficient=0.0).leak == 0.0
    rig = process_config_for(RIG, level0=10.0, leak_start=5.0)
    assert (rig.plant.leak, rig.plant.leak_start) == (0.2 * RIG.discharge, 5.0)
    for bad in (dict(coefficient=-1.0), dict(coefficient=math.nan), dict(start=math.inf)):
        with pytest.raises(ConfigError, match="--leak"):
            with_leak(RIG, **bad)


def test_the_model_floor_must_lie_below_the_tank_s_height():
    gains = PiSmcGains(Kp=10.0, Ki=2.0, k=5.0, ksc=1.5)
    assert PiSmcLaw(gains, plant=RIG, model_level_floor=69.9).model_level_floor == 69.9
    for floor in (-0.1, RIG.H, math.inf, math.nan):
        with pytest.raises(ConfigError, match="--model-floor"):
            PiSmcLaw(gains, plant=RIG, model_level_floor=floor)


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("sensor:25@1", "0 to 24 mA"),
        ("sensor:-0.5@1", "0 to 24 mA"),
        ("inflow:-3@1", ">= 0 cm^3/s"),
        ("inflow:inf@1", ">= 0 cm^3/s"),
        ("io:2@1", "KIND[:VALUE]@START[:END]"),
        ("sensor@1", "KIND[:VALUE]@START[:END]"),
        ("io@-1", ">= 0 s"),
        ("io@5:5", "end > start"),
        ("valve@3", "valid: sensor, inflow, io"),
    ],
)
def test_fault_values_and_windows_are_checked(spec, fragment):
    with pytest.raises(ConfigError, match=re.escape(fragment)) as caught:
        parse_fault(spec)
    assert str(caught.value).startswith("--fault ")
    assert parse_fault("sensor:22@30") == Fault("sensor", 30.0, math.inf, 22.0)


# ---------------------------------------------------------------------- ISE and TV(u)
SAMPLES = st.lists(
    st.tuples(
        st.integers(1, 3),  # deadlines since the previous sample (a skipped one: 2 or 3)
        st.one_of(st.floats(-50.0, 50.0), st.just(math.nan)),  # e; NaN: no level
        st.floats(0.0, 500.0),  # u
        st.booleans(),  # the command reached the process
    ),
    max_size=60,
)


@settings(max_examples=200, deadline=None)
@given(samples=SAMPLES)
def test_tracking_metrics_are_the_trapezoid_of_e2_and_the_variation_of_u(samples):
    metrics = TrackingMetrics()
    t, ts, errors, sent = 0.0, [], [], []
    for gap, error, inflow, reached in samples:
        t += 0.1 * gap
        ts.append(t)
        errors.append(error)
        metrics.add_error(t, error)
        if reached:
            sent.append(inflow)
            metrics.add_command(inflow)
    ise = time = 0.0
    for i in range(1, len(ts)):
        if not (math.isnan(errors[i]) or math.isnan(errors[i - 1])):
            ise += 0.5 * (ts[i] - ts[i - 1]) * (errors[i] ** 2 + errors[i - 1] ** 2)
            time += ts[i] - ts[i - 1]
    assert metrics.ise == pytest.approx(ise, rel=1e-12, abs=1e-12)
    assert metrics.ise_time == pytest.approx(time, rel=1e-12, abs=1e-12)
    assert metrics.tv_u == pytest.approx(float(np.abs(np.diff(sent)).sum()), abs=1e-9)
