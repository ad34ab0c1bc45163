"""The signal chain: transmitter, NAMUR limits, DAQ, valve and its inverse, I/P, lag."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from smcjax.bridge import (
    DaqChannel,
    EqualPercentageValve,
    LevelTransmitter,
    ValveLag,
    current_to_position,
    current_to_pressure,
    is_namur_failure,
    position_to_current,
    pressure_to_position,
)


def test_transmitter_spans_four_to_twenty_milliamps_and_saturates_like_namur():
    lt = LevelTransmitter(span_cm=70.0)
    assert lt.current(0.0) == 4.0 and lt.current(70.0) == 20.0 and lt.current(35.0) == 12.0
    assert lt.current(-5.0) == 3.8 and lt.current(80.0) == 20.5
    assert lt.level(12.0) == 35.0
    assert not is_namur_failure(lt.current(-5.0)) and not is_namur_failure(lt.current(80.0))


@pytest.mark.parametrize(
    ("current", "failed"),
    [(3.6, True), (3.61, False), (20.99, False), (21.0, True), (0.0, True), (math.nan, True)],
)
def test_namur_failure_limits(current, failed):
    assert is_namur_failure(current) is failed


def test_daq_quantises_to_one_lsb_over_its_range():
    daq = DaqChannel(bits=12, low=0.0, high=20.0)
    assert daq.lsb == pytest.approx(20.0 / 4095)
    for value in (4.0, 7.77, 12.3456, 19.99):
        assert abs(daq.quantise(value) - value) <= daq.lsb / 2 + 1e-12
    assert daq.quantise(25.0) == 20.0 and daq.quantise(-1.0) == 0.0
    assert DaqChannel(bits=0).quantise(7.77) == 7.77


@given(flow=st.floats(416.6667 / 50.0 * (1 + 1e-9), 416.6667))
def test_the_inverse_characteristic_inverts_the_valve(flow):
    valve = EqualPercentageValve(max_flow=416.6667, rangeability=50.0)
    assert valve.flow(valve.position(flow)) == pytest.approx(flow, rel=1e-12)


def test_equal_percentage_shape_and_zero_flow():
    valve = EqualPercentageValve(max_flow=400.0, rangeability=50.0)
    assert valve.flow(1.0) == 400.0
    assert valve.flow(0.5) == pytest.approx(400.0 / math.sqrt(50.0))
    # Equal percentage: the same travel gives the same relative change of flow.
    assert valve.flow(0.7) / valve.flow(0.6) == pytest.approx(valve.flow(0.4) / valve.flow(0.3))
    assert valve.flow(0.0) == 0.0  # tight shut-off
    assert valve.position(0.0) == 0.0 and valve.position(-5.0) == 0.0
    assert valve.position(valve.min_controllable_flow * 0.99) == 0.0
    assert valve.position(1e9) == 1.0 and valve.position(math.nan) == 0.0


def test_current_to_pressure_to_position_air_to_open():
    assert current_to_pressure(4.0) == 3.0 and current_to_pressure(20.0) == 15.0
    assert current_to_pressure(12.0) == 9.0
    assert pressure_to_position(3.0) == 0.0 and pressure_to_position(15.0) == 1.0
    assert current_to_position(0.0) == 0.0  # a dead loop closes the valve
    assert current_to_position(position_to_current(0.37)) == pytest.approx(0.37)
    assert position_to_current(math.nan) == 4.0


def test_valve_lag_is_first_order():
    lag = ValveLag(tau=2.0, position=0.0)
    for _ in range(200):
        lag.advance(1.0, 0.01)
    assert lag.position == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    instant = ValveLag(tau=0.0)
    assert instant.advance(0.3, 0.1) == 0.3
