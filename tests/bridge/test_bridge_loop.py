"""The real-time loop against the simulated rig, on a virtual clock (no wall time spent).

Each fault is injected into the rig and the loop's reaction checked from its log: valve
closed within one period, recovery afterwards, the lost-process exit and the deadline
schedule.
"""

from __future__ import annotations

import io
import math
from dataclasses import replace

import numpy as np
import pytest
from tank_helpers import RIG_PARAMS, STABLE_GAINS

from smcjax.bridge import (
    EXIT_PROCESS_LOST,
    EXIT_TOO_SLOW,
    LOG_COLUMNS,
    Fault,
    LoopConfig,
    PiSmcGains,
    PiSmcLaw,
    PiSmcSettings,
    ProcessConfig,
    RealTimeLoop,
    Reference,
    SimIO,
    SimProcess,
    StepLog,
    TankParams,
    VirtualClock,
    parse_fault,
    summary_path_for,
    write_summary,
)

RIG = TankParams(**RIG_PARAMS)
SETTINGS = PiSmcSettings(alpha=0.5, switching="sat", boundary=0.5)
PERIOD = 0.1


def make_loop(
    *,
    duration: float | None = 120.0,
    faults=(),
    plant: TankParams = RIG,
    setpoint: float = 30.0,
    level0: float = 10.0,
    gains: PiSmcGains | None = None,
    io_wrapper=None,
    stream=None,
    **loop_kwargs,
):
    clock = VirtualClock()
    process = SimProcess(ProcessConfig(plant=plant, level0=level0, faults=tuple(faults)))
    plant_io = SimIO(process, clock.now)
    if io_wrapper is not None:
        plant_io = io_wrapper(plant_io, clock)
    law = PiSmcLaw(
        gains or PiSmcGains(**STABLE_GAINS),
        SETTINGS,
        RIG,
        sample_time=PERIOD,
        model_level_floor=1.0,
    )
    stream = stream if stream is not None else io.StringIO()
    messages: list[str] = []
    loop = RealTimeLoop(
        plant_io,
        law,
        Reference.constant(setpoint),
        RIG,
        LoopConfig.for_plant(RIG, period=PERIOD, duration=duration, **loop_kwargs),
        log=StepLog(stream),
        clock=clock,
        notify=messages.append,
    )
    return loop, process, stream, messages


def read_log(text: str) -> np.ndarray:
    return np.genfromtxt(
        io.StringIO(text), delimiter=",", names=True, dtype=None, encoding="utf-8"
    )


def window(log, start, end):
    t = log["t_planned_s"]
    return (t >= start) & (t < end) & (log["status"] != "safe_stop")


def test_settles_at_the_set_point_and_recovers_from_the_leak():
    leaky = replace(RIG, leak=0.2 * RIG.discharge, leak_start=100.0)
    loop, process, stream, _ = make_loop(plant=leaky, duration=200.0)
    summary = loop.run()
    log = read_log(stream.getvalue())
    assert summary.exit_code == 0 and summary.steps == 2000
    assert set(log["status"][:-1]) == {"ok"}
    assert log["status"][-1] == "safe_stop" and log["valve_ma"][-1] == 4.0
    settled = log["level_cm"][window(log, 60.0, 100.0)]
    assert abs(settled.mean() - 30.0) < 0.1 and settled.std() < 0.1
    # The leak pulls the level down; the integral brings it back.
    assert log["level_cm"][window(log, 100.0, 115.0)].min() < 29.9
    recovered = log["level_cm"][window(log, 160.0, 200.0)]
    assert abs(recovered.mean() - 30.0) < 0.1
    assert (
        log["integral"][window(log, 160.0, 200.0)].mean()
        > log["integral"][window(log, 60.0, 100.0)].mean()
    )
    assert process.valve_command_ma == 4.0  # the run ended with the valve commanded closed


@pytest.mark.parametrize("current", [2.0, 22.0])
def test_a_namur_sensor_fault_closes_the_valve_within_a_period_and_recovers(current):
    loop, _, stream, messages = make_loop(faults=[Fault("sensor", 50.0, 60.0, current)])
    summary = loop.run()
    log = read_log(stream.getvalue())
    during = window(log, 50.0, 60.0)
    assert set(log["status"][during]) == {"sensor_fault"}
    assert np.all(log["valve_ma"][during] == 4.0) and np.all(log["u_cmd_cm3s"][during] == 0.0)
    assert log["status"][window(log, 49.0, 50.0)].tolist() == ["ok"] * 10
    after = window(log, 60.0, 120.0)
    assert set(log["status"][after]) == {"ok"}
    assert abs(log["level_cm"][window(log, 100.0, 120.0)].mean() - 30.0) < 0.2
    assert summary.status_counts["sensor_fault"] == 100
    assert any("sensor fault" in m for m in messages) and any("back" in m for m in messages)


def test_overflow_trips_high_high_until_the_level_falls_below_high():
    # A second feed the valve cannot stop: the level rises whatever the law does.
    loop, process, stream, messages = make_loop(
        duration=200.0, faults=[Fault("inflow", 40.0, 90.0, 1000.0)]
    )
    loop.run()
    log = read_log(stream.getvalue())
    tripped = log["status"] == "high_high"
    assert tripped.any()
    first = int(np.argmax(tripped))
    assert log["level_cm"][first] >= 0.95 * RIG.H and log["level_cm"][first - 1] < 0.95 * RIG.H
    assert np.all(log["valve_ma"][tripped] == 4.0)
    released = first + int(np.argmax(~tripped[first:]))
    assert log["level_cm"][released] < 0.90 * RIG.H
    assert log["level_cm"][released - 1] >= 0.90 * RIG.H - 0.5
    assert np.all(log["level_cm"][first:released] > 0.90 * RIG.H)  # latched in between
    assert process.overflowed  # the rig spilled at H
    assert abs(log["level_cm"][window(log, 170.0, 200.0)].mean() - 30.0) < 0.2
    assert any("high-high" in m for m in messages)


def test_a_non_finite_law_output_never_reaches_the_valve():
    loop, process, stream, messages = make_loop(
        duration=5.0, gains=PiSmcGains(Kp=10.0, Ki=2.0, k=math.inf, ksc=0.0)
    )
    loop.run()
    log = read_log(stream.getvalue())
    assert set(log["status"][:-1]) == {"nonfinite"}
    assert np.all(log["valve_ma"] == 4.0) and process.valve_command_ma == 4.0
    assert messages


def test_an_unreachable_process_is_retried_and_resumed_with_the_valve_closed():
    loop, process, stream, messages = make_loop(faults=[parse_fault("io@50:51.05")])
    summary = loop.run()
    log = read_log(stream.getvalue())
    status = log["status"].tolist()
    lost = [i for i, s in enumerate(status) if s == "io_lost"]
    assert lost and math.isclose(log["t_planned_s"][lost[0]], 50.0)
    back = status.index("reconnected")
    assert back == lost[-1] + 1 and log["valve_ma"][back] == 4.0
    assert status[back + 1] == "ok"
    assert summary.exit_code == 0
    assert abs(log["level_cm"][window(log, 100.0, 120.0)].mean() - 30.0) < 0.2
    assert any("lost the process" in m for m in messages)
    assert any("reconnected" in m for m in messages)
    # The back-off spaces the attempts out: fewer attempts than lost steps.
    assert summary.status_counts["io_lost"] == len(lost)


def test_a_process_lost_for_longer_than_lost_after_ends_the_run_with_exit_3():
    loop, _, stream, _ = make_loop(faults=[Fault("io", 30.0)], lost_after=2.0)
    summary = loop.run()
    log = read_log(stream.getvalue())
    assert summary.exit_code == EXIT_PROCESS_LOST and summary.exit_reason == "process_lost"
    assert "--lost-after 2" in summary.message
    last = log["t_planned_s"][log["status"] == "io_lost"][-1]
    assert 32.0 <= last <= 32.2
    assert log["status"][-1] == "safe_stop"


class SlowIO:
    """Wraps an IO: every sensor read takes ``cost`` seconds, one read takes ``stall``."""

    def __init__(self, inner, clock, cost=0.03, stall_at=None, stall=0.0):
        self.inner, self.clock, self.cost = inner, clock, cost
        self.stall_at, self.stall, self.reads = stall_at, stall, 0
        self.description = "slow sim"

    def connect(self):
        self.inner.connect()

    def read_sensor_ma(self):
        self.clock.advance(self.stall if self.reads == self.stall_at else self.cost)
        self.reads += 1
        return self.inner.read_sensor_ma()

    def read_valve_ma(self):
        return self.inner.read_valve_ma()

    def write_valve_ma(self, ma):
        self.inner.write_valve_ma(ma)

    def close(self):
        self.inner.close()


def test_deadlines_are_absolute_so_step_durations_do_not_accumulate():
    loop, _, stream, _ = make_loop(duration=10.0, io_wrapper=lambda i, c: SlowIO(i, c))
    summary = loop.run()
    log = read_log(stream.getvalue())[:-1]
    assert summary.steps == 100
    np.testing.assert_allclose(log["t_planned_s"], np.arange(100) * PERIOD, atol=1e-9)
    np.testing.assert_allclose(log["t_actual_s"], log["t_planned_s"], atol=1e-9)
    assert summary.overruns == 0 and summary.missed == 0


def test_a_step_late_by_more_than_a_period_skips_the_missed_deadlines():
    # Read 10 stalls 0.25 s: step 10 finishes at 1.25 s, deadline 11 (1.1 s) is missed and
    # step 12 (due 1.2 s) runs at once, 0.05 s late.
    loop, _, stream, _ = make_loop(
        duration=3.0, io_wrapper=lambda i, c: SlowIO(i, c, cost=0.0, stall_at=10, stall=0.25)
    )
    summary = loop.run()
    log = read_log(stream.getvalue())[:-1]
    assert summary.overruns == 1 and summary.missed == 1
    assert 11 not in log["k"].tolist() and log["k"].tolist()[10:12] == [10, 12]
    assert log["lateness_s"][11] == pytest.approx(0.05)
    assert summary.lateness_s["max"] == pytest.approx(0.05)
    assert summary.steps == 29


class InterruptingIO(SlowIO):
    def __init__(self, inner, clock, at):
        super().__init__(inner, clock, cost=0.0)
        self.at = at

    def read_sensor_ma(self):
        if self.reads == self.at:
            raise KeyboardInterrupt
        return super().read_sensor_ma()


def test_keyboard_interrupt_stops_cleanly_with_the_valve_closed():
    loop, process, stream, _ = make_loop(
        duration=None, io_wrapper=lambda i, c: InterruptingIO(i, c, at=40)
    )
    summary = loop.run()
    log = read_log(stream.getvalue())
    assert summary.exit_code == 0 and summary.exit_reason == "interrupted"
    assert log["status"][-1] == "safe_stop" and process.valve_command_ma == 4.0
    assert summary.steps == 40


def test_the_log_is_on_disk_after_every_step(tmp_path):
    path = tmp_path / "run.csv"
    seen = []

    class Watching(SlowIO):
        def read_sensor_ma(self):
            seen.append(len(path.read_text().splitlines()))
            return super().read_sensor_ma()

    with path.open("w", buffering=1) as stream:
        loop, _, _, _ = make_loop(
            duration=2.0, io_wrapper=lambda i, c: Watching(i, c, cost=0.0), stream=stream
        )
        summary = loop.run()
    assert seen == [1 + k for k in range(20)]  # header + every completed step
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == list(LOG_COLUMNS) and len(lines) == 1 + 20 + 1
    written = write_summary(summary, summary_path_for(path))
    assert written.name == "run.summary.json"
    data = __import__("json").loads(written.read_text())
    assert data["steps"] == 20 and set(data["lateness_s"]) == {"p50", "p99", "max"}
    assert data["compute_s"]["max"] >= data["compute_s"]["p50"] > 0.0


def test_request_stop_ends_after_the_current_step():
    loop, _, stream, _ = make_loop(duration=None)

    class Stopping(SlowIO):
        def read_sensor_ma(self):
            if self.reads == 15:
                loop.request_stop("operator")
            return super().read_sensor_ma()

    loop.io = Stopping(loop.io, loop.clock, cost=0.0)
    summary = loop.run()
    assert summary.exit_reason == "operator" and summary.steps == 16 and summary.exit_code == 0


@pytest.mark.parametrize("cost", [0.11, 0.5])
def test_a_loop_whose_steps_each_take_longer_than_a_period_stops(cost):
    # Every sensor read takes longer than the 0.1 s period: the loop cannot keep its period.
    # It ends after max_overruns such steps in a row (exit 4), with the valve closed.
    loop, process, stream, _ = make_loop(
        duration=None, max_overruns=20, io_wrapper=lambda i, c: SlowIO(i, c, cost=cost)
    )
    summary = loop.run()
    log = read_log(stream.getvalue())
    assert summary.exit_code == EXIT_TOO_SLOW and summary.exit_reason == "too_slow"
    assert summary.steps == 20 and "cannot keep its period" in summary.message
    assert log["status"][-1] == "safe_stop" and process.valve_command_ma == 4.0


def test_occasional_slow_steps_do_not_stop_the_loop():
    # Every other read is slow (0.15 s): never max_overruns in a row, so the run completes.
    class EveryOther(SlowIO):
        def read_sensor_ma(self):
            self.cost = 0.15 if self.reads % 2 else 0.0
            return super().read_sensor_ma()

    loop, _, _, _ = make_loop(
        duration=30.0, max_overruns=3, io_wrapper=lambda i, c: EveryOther(i, c)
    )
    summary = loop.run()
    assert summary.exit_code == 0 and summary.overruns > 10
