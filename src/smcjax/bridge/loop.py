"""The fixed-rate real-time loop: schedule, signal chain, interlocks, log and summary.

Scheduling
    Step k is due at the absolute deadline start + k * period on a monotonic clock, so the
    schedule never drifts (sleeping one period after each step would add every step's own
    duration). A step that starts late runs at once; if it is late by a whole period or more
    the deadlines already passed are skipped (counted as ``missed``), keeping the grid. The
    integral then advances by the nominal time since the last executed sample. The clock and
    the sleep are injected: :class:`ScaledClock` runs ``speed`` times faster than real time
    (for tests against the simulated process), :class:`VirtualClock` never waits at all.

One step
    read the transmitter current -> NAMUR check -> level -> high-high interlock -> (the
    scenario's estimator, ``smcjax.bridge.feedback``) -> law (5.9) -> inverse valve
    characteristic -> valve current -> write. Any fault closes the valve in
    the same step, i.e. within one period of the fault's first sample:

    * ``sensor_fault``: a current <= 3.6 mA or >= 21 mA (NAMUR NE 43) or not a number. The
      law is held (its integral frozen); when the signal returns it restarts (as
      ``LoopConfig.start`` says: by default from the integral it held).
    * ``high_high``: the level reached the high-high limit (default 95 % of H). The valve
      stays closed until the level falls below the high limit (default 90 %), then the law
      restarts.
    * ``nonfinite``: the law's output was NaN or inf (never sent: the valve closes).
    * ``io_lost``: a read or write failed. The loop retries every step at first, then with
      a doubling back-off (up to ``max_backoff``); on reconnecting it first commands the valve
      closed (``reconnected``) and then restarts the law. If the process stays lost
      for longer than ``lost_after`` the run ends with exit code 3.
    * a stop request (Ctrl-C, SIGTERM, :meth:`RealTimeLoop.request_stop`) ends the run after
      the current step with exit code 0; the loop sleeps in slices of at most 50 ms wall, so
      that a long wait for the next deadline ends at once too.
    * a run whose process never answered, or that ended while it was unreachable
      (or could not command the valve closed at the end), exits with code 3 whatever ended
      it: the valve was not under control.
    * ``too_slow``: ``max_overruns`` steps in a row each took longer than a period, or the
      simulated rig could not integrate up to the clock's time
      (:class:`~smcjax.bridge.ProcessTooSlowError`): the loop cannot keep its period and the
      run ends with exit code 4.

    Whatever ends the run, the last command is the safe one (4 mA: closed) and a final log
    row says so (status ``safe_stop``).

Log
    One CSV row per step (see :data:`LOG_COLUMNS`), written and flushed as soon as the step
    ends, so a killed process leaves every completed step on disk. Times (``t_*``,
    ``lateness_s``) are on the loop's clock, which is process time: wall time times
    ``speed``. ``compute_s`` and ``io_s`` are always wall seconds.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

from .._spec.errors import ConfigError
from .._spec.text import quoted
from .feedback import OutputFeedback
from .gains import DEFAULT_SIMULATION, Reference, TankParams
from .io.base import ProcessIO, ProcessIOError, ProcessTooSlowError
from .law import PiSmcLaw
from .signals import (
    DEFAULT_RANGEABILITY,
    SAFE_VALVE_MA,
    EqualPercentageValve,
    LevelTransmitter,
    check_rangeability,
    current_to_position,
    current_to_pressure,
    is_namur_failure,
    position_to_current,
)
from .summary import (
    EXIT_OK,
    EXIT_PROCESS_LOST,
    EXIT_TOO_SLOW,
    RunSummary,
    TrackingMetrics,
    percentiles,
)

LOG_COLUMNS = (
    "k",
    "t_planned_s",
    "t_actual_s",
    "lateness_s",
    "compute_s",
    "io_s",
    "setpoint_cm",
    "level_cm",
    "sensor_ma",
    "u_law_cm3s",
    "u_cmd_cm3s",
    "valve_x",
    "valve_ma",
    "valve_psi",
    "e_cm",
    "s",
    "integral",
    "status",
)

STATUSES = (
    "ok",
    "sensor_fault",
    "high_high",
    "nonfinite",
    "io_lost",
    "reconnected",
    "safe_stop",
)

#: How the law's integral (re)starts: see :class:`LoopConfig`.
START_MODES = ("auto", "bumpless", "cold")
#: The interlock's default limits [% of the tank's height H]: close at high-high, release
#: below high.
HIGH_HIGH_PCT = 95.0
HIGH_PCT = 90.0

#: The longest a stop request waits while the loop sleeps towards its next deadline [wall s].
_STOP_POLL_S = 0.05


class ScaledClock:
    """A monotonic clock starting at 0 that runs ``speed`` times faster than real time.

    ``now()`` is in process seconds; ``sleep(d)`` waits d / speed wall seconds.
    """

    def __init__(self, speed: float = 1.0) -> None:
        if not (speed > 0.0 and math.isfinite(speed)):
            raise ConfigError(f"speed (--speed) must be a finite number > 0, got {speed}")
        self.speed = float(speed)
        self._origin = time.monotonic()

    def restart(self) -> None:
        """Make now() read 0 again."""
        self._origin = time.monotonic()

    def now(self) -> float:
        """Process time since the clock was made [s]."""
        return (time.monotonic() - self._origin) * self.speed

    def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` of process time."""
        if seconds > 0.0:
            time.sleep(seconds / self.speed)


class VirtualClock:
    """A clock that only moves when slept on (or advanced): a run takes no wall time at all.

    :meth:`advance` lets time pass without a sleep, which is how tests emulate a slow step.
    """

    def __init__(self, start: float = 0.0) -> None:
        self.time = float(start)
        self.speed = math.inf

    def restart(self) -> None:
        """Make now() read 0 again."""
        self.time = 0.0

    def now(self) -> float:
        """The virtual time [s]."""
        return self.time

    def sleep(self, seconds: float) -> None:
        """Advance the virtual time by ``seconds``."""
        if seconds > 0.0:
            self.time += seconds

    def advance(self, seconds: float) -> None:
        """Let time pass without sleeping (a slow step)."""
        self.time += seconds


@dataclass(frozen=True)
class LoopConfig:
    """Settings of a real-time run, validated when made.

    Attributes
    ----------
    period : float
        Sample period Ts [s of process time], a finite number > 0.
    duration : float or None
        Run length [s], > 0: round(duration / period) steps (at least one); None (or inf)
        runs until stopped.
    high_high_cm, high_cm : float
        Interlock: close the valve at level >= high_high_cm, release below high_cm
        (< high_high_cm). :meth:`for_plant` gives them in % of the tank's height.
    lost_after : float
        End the run (exit code 3) if the process has not answered for this long [s], a
        finite number >= 0.
    max_backoff : float
        Longest wait between reconnection attempts [s], > 0.
    start : str
        How the law's integral starts, and restarts after a fault (:data:`START_MODES`):
        ``auto`` (default) is bumpless when the valve is open (taking over a running loop)
        and otherwise keeps the law's own integral: 0 at the first sample, as ``smcjax
        simulate`` starts, and the integral held through a fault after one (the interlock,
        not the law, closed the valve). ``bumpless`` always starts from the valve's command,
        ``cold`` never does. A bumpless integral is clipped to
        :meth:`PiSmcLaw.integral_range`.
    rangeability : float
        R_v of the valve, for the inverse characteristic (a finite number > 1).
    max_overruns : int
        End the run (exit code 4) after this many consecutive steps whose own work (I/O and
        law) took longer than a period: the loop cannot keep its period.

    Raises
    ------
    ConfigError
        A value outside the range given above (one line naming it, and its ``tank run``
        option where it has one).
    """

    period: float = DEFAULT_SIMULATION["sample_time"]
    duration: float | None = DEFAULT_SIMULATION["t1"]
    high_high_cm: float = HIGH_HIGH_PCT / 100.0 * TankParams().H
    high_cm: float = HIGH_PCT / 100.0 * TankParams().H
    lost_after: float = 5.0
    max_backoff: float = 2.0
    start: str = "auto"
    rangeability: float = DEFAULT_RANGEABILITY
    max_overruns: int = 50

    def __post_init__(self) -> None:
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ConfigError(
                f"period (--period) must be a finite number > 0 s, got {self.period}"
            )
        if self.duration is not None and math.isinf(self.duration) and self.duration > 0.0:
            object.__setattr__(self, "duration", None)  # inf: until stopped, as None
        if self.duration is not None and not self.duration > 0.0:
            raise ConfigError(
                f"duration (--duration) must be > 0 s (inf: until stopped), got {self.duration}"
            )
        if not self.high_cm < self.high_high_cm:
            raise ConfigError(
                f"the high limit ({self.high_cm:g} cm) must be below the high-high limit "
                f"({self.high_high_cm:g} cm)"
            )
        if not (self.lost_after >= 0.0 and math.isfinite(self.lost_after)):
            raise ConfigError(
                f"--lost-after must be a finite number >= 0 s, got {self.lost_after}"
            )
        if not (self.max_backoff > 0.0 and math.isfinite(self.max_backoff)):
            raise ConfigError(f"max_backoff must be a finite number > 0 s, got {self.max_backoff}")
        if self.start not in START_MODES:
            raise ConfigError(
                f"unknown start {quoted(self.start)}; valid: {', '.join(START_MODES)}"
            )
        check_rangeability(self.rangeability)
        if not self.max_overruns >= 1:
            raise ConfigError(f"max_overruns must be >= 1, got {self.max_overruns}")

    @staticmethod
    def for_plant(
        plant: TankParams,
        *,
        high_high_pct: float = HIGH_HIGH_PCT,
        high_pct: float = HIGH_PCT,
        **kwargs: Any,
    ) -> LoopConfig:
        """The interlock limits in % of the tank's height H (``--high-high``, ``--high``).

        Parameters
        ----------
        plant : TankParams
            The tank.
        high_high_pct, high_pct : float
            0 < high_pct < high_high_pct <= 100 (defaults 95 and 90).
        **kwargs
            The other :class:`LoopConfig` fields.
        """
        if not 0.0 < high_pct < high_high_pct <= 100.0:
            raise ConfigError(
                f"--high {high_pct:g} and --high-high {high_high_pct:g} need "
                "0 < high < high-high <= 100 (% of H)"
            )
        return LoopConfig(
            high_high_cm=high_high_pct / 100.0 * plant.H,
            high_cm=high_pct / 100.0 * plant.H,
            **kwargs,
        )


class StepLog:
    """The CSV log, one line per step, flushed line by line.

    Parameters
    ----------
    stream : text stream
        Where to write; the caller owns it.
    extra : tuple of str, optional
        Columns after :data:`LOG_COLUMNS`: an estimator's
        (:attr:`~smcjax.bridge.feedback.OutputFeedback.log_columns`).
    """

    def __init__(self, stream: IO[str], extra: tuple[str, ...] = ()) -> None:
        self.stream = stream
        self.columns = (*LOG_COLUMNS, *extra)
        self.stream.write(",".join(self.columns) + "\n")
        self.stream.flush()

    def write(self, row: dict[str, Any]) -> None:
        """Write one row (missing numbers as empty fields: NaN reads back as NaN in NumPy)."""
        fields = []
        for name in self.columns:
            value = row.get(name, math.nan)
            if isinstance(value, float):
                fields.append("nan" if math.isnan(value) else f"{value:.10g}")
            else:
                fields.append(str(value))
        self.stream.write(",".join(fields) + "\n")
        self.stream.flush()


class RealTimeLoop:
    """Run the PI-SMC law against a process at a fixed rate (see the module docstring).

    Parameters
    ----------
    io : ProcessIO
        The process: :class:`~smcjax.bridge.SimIO` or :class:`~smcjax.bridge.ModbusProcessIO`
        (:func:`~smcjax.bridge.open_io` makes either from a URL).
    law : PiSmcLaw
        The controller; its ``sample_time`` should equal ``config.period``.
    reference : Reference
        h_d(t), with t the run's time from its first deadline.
    plant : TankParams
        The tank (transmitter span H, valve's F_in_max).
    config : LoopConfig
        Period, duration, limits.
    log : StepLog, optional
        Where the rows go (none: not logged).
    clock : ScaledClock or VirtualClock, optional
        Default ``ScaledClock(1.0)``: real time. :meth:`run` restarts it at 0, so that the
        run's time is the clock's (and the simulated rig's, for :class:`SimIO`).
    notify : callable, optional
        Called with one-line messages on fault transitions; default prints to stderr.
    feedback : OutputFeedback, optional
        What the law reads in place of the measured level (``smcjax.bridge.feedback``): the
        scenario's estimator, which restarts from the reading whenever the law does (the
        first sample, after a fault) and updates over the time since the previous sample;
        with a replayed realisation, the scenario's sensor model first. Its
        ``log_columns`` go to the log (give the :class:`StepLog` them as ``extra``).
    """

    def __init__(
        self,
        io: ProcessIO,
        law: PiSmcLaw,
        reference: Reference,
        plant: TankParams,
        config: LoopConfig,
        *,
        log: StepLog | None = None,
        clock: ScaledClock | VirtualClock | None = None,
        notify: Callable[[str], None] | None = None,
        feedback: OutputFeedback | None = None,
    ) -> None:
        self.io = io
        self.feedback = feedback
        self.law = law
        self.reference = reference
        self.plant = plant
        self.config = config
        self.log = log
        self.clock = clock if clock is not None else ScaledClock(1.0)
        self.notify = notify if notify is not None else _print_stderr
        self.transmitter = LevelTransmitter(span_cm=plant.H)
        self.valve = EqualPercentageValve(plant.F_in_max, config.rangeability)
        self._stop_reason: str | None = None
        self.rows: list[dict[str, Any]] = []
        self.keep_rows = False

    # ------------------------------------------------------------- control
    def request_stop(self, reason: str = "stopped") -> None:
        """Ask the loop to end after the current step (safe from a signal handler)."""
        self._stop_reason = reason

    @property
    def stop_requested(self) -> bool:
        """A stop has been requested."""
        return self._stop_reason is not None

    # ------------------------------------------------------------------ run
    def run(self) -> RunSummary:
        """Run until the duration is over, a stop is requested or the process is lost."""
        cfg = self.config
        period = cfg.period
        clock = self.clock
        wall_start = time.perf_counter()
        summary = RunSummary(period_s=period, speed=getattr(clock, "speed", 1.0))
        summary.io = getattr(self.io, "description", "")
        lateness: list[float] = []
        compute: list[float] = []
        io_times: list[float] = []
        counts: dict[str, int] = {}
        tracking = TrackingMetrics()
        n_steps = None if cfg.duration is None else max(1, round(cfg.duration / period))

        connected = False
        lost_since: float | None = None
        backoff = period
        next_retry = -math.inf
        last_error = ""
        restart_pending = True  # the first good sample starts the law (see LoopConfig.start)
        held_inflow = 0.0  # the inflow the process was last told to pass
        sensor_failed = False
        tripped = False
        last_level = math.nan
        last_setpoint = math.nan
        k = 0
        k_last: int | None = None
        reached = False  # the process answered at least once
        slow_steps = 0  # consecutive steps whose own work took longer than a period
        poll = _STOP_POLL_S * getattr(clock, "speed", 1.0)

        # Run time and clock time coincide (the simulated rig's clock is the loop's).
        clock.restart()
        start = clock.now()
        try:
            try:
                self.io.connect()
                connected = True
                held_inflow = self.valve.flow(current_to_position(self.io.read_valve_ma()))
                reached = True
            except ProcessIOError as exc:
                connected, lost_since, last_error = False, start, str(exc)
                self.notify(f"cannot reach the process at {summary.io}: {exc}; retrying")
            while not self.stop_requested and (n_steps is None or k < n_steps):
                planned = start + k * period
                now = clock.now()
                # Sleep in short slices, so that a stop request (a signal) ends a long wait.
                while now < planned and not self.stop_requested:
                    clock.sleep(min(planned - now, poll))
                    now = clock.now()
                if self.stop_requested:
                    break
                t_run = planned - start
                setpoint, setpoint_rate = self.reference(t_run)
                row: dict[str, Any] = {
                    "k": k,
                    "t_planned_s": t_run,
                    "t_actual_s": now - start,
                    "lateness_s": now - planned,
                    "setpoint_cm": setpoint,
                }
                status = "ok"
                io_time = 0.0
                compute_time = 0.0
                valve_ma = SAFE_VALVE_MA
                inflow = 0.0

                if not connected:
                    status = "io_lost"
                    if now >= next_retry:
                        io_start = time.perf_counter()
                        try:
                            self.io.connect()
                            self.io.write_valve_ma(SAFE_VALVE_MA)
                            connected, status, reached = True, "reconnected", True
                            held_inflow, restart_pending = 0.0, True
                            self.notify(
                                f"reconnected to the process at {summary.io} after "
                                f"{now - (lost_since if lost_since is not None else now):.3g} s;"
                                " valve commanded closed, control resumes"
                            )
                            lost_since, backoff = None, period
                        except ProcessIOError as exc:
                            last_error = str(exc)
                            self.io.close()
                            next_retry = now + backoff
                            backoff = min(2.0 * backoff, max(cfg.max_backoff, period))
                        io_time = time.perf_counter() - io_start
                else:
                    io_start = time.perf_counter()
                    try:
                        sensor_ma = float(self.io.read_sensor_ma())
                    except ProcessIOError as exc:
                        status, sensor_ma = "io_lost", math.nan
                        connected, last_error = False, str(exc)
                        lost_since, next_retry, backoff = now, now + period, 2.0 * period
                        self.io.close()
                        self.notify(f"lost the process at {summary.io}: {exc}; retrying")
                    io_time = time.perf_counter() - io_start
                    if connected:
                        compute_start = time.perf_counter()
                        row["sensor_ma"] = sensor_ma
                        status, inflow, valve_ma, sensor_failed, tripped, restart_pending = (
                            self._control(
                                row,
                                sensor_ma,
                                setpoint,
                                setpoint_rate,
                                held_inflow,
                                sensor_failed,
                                tripped,
                                restart_pending,
                                dt=period * (k - k_last if k_last is not None else 1),
                                k=k,
                            )
                        )
                        compute_time = time.perf_counter() - compute_start
                        io_start = time.perf_counter()
                        try:
                            self.io.write_valve_ma(valve_ma)
                            held_inflow = inflow
                        except ProcessIOError as exc:
                            status = "io_lost"
                            connected, last_error = False, str(exc)
                            lost_since, next_retry, backoff = now, now + period, 2.0 * period
                            self.io.close()
                            self.notify(f"lost the process at {summary.io}: {exc}; retrying")
                        io_time += time.perf_counter() - io_start
                        if math.isfinite(row.get("level_cm", math.nan)):
                            last_level = row["level_cm"]
                last_setpoint = setpoint
                row.update(
                    {
                        "compute_s": compute_time,
                        "io_s": io_time,
                        "u_cmd_cm3s": inflow,
                        "valve_x": current_to_position(valve_ma),
                        "valve_ma": valve_ma,
                        "valve_psi": current_to_pressure(valve_ma),
                        "status": status,
                    }
                )
                self._write(row)
                tracking.add_error(t_run, setpoint - row.get("level_cm", math.nan))
                if status != "io_lost":  # a step that reached the process sent its command
                    tracking.add_command(inflow)
                counts[status] = counts.get(status, 0) + 1
                lateness.append(row["lateness_s"])
                compute.append(compute_time)
                io_times.append(io_time)
                summary.steps += 1
                k_last = k

                finished = clock.now()
                if finished > planned + period:
                    summary.overruns += 1
                slow_steps = slow_steps + 1 if finished - now > period else 0
                if slow_steps >= cfg.max_overruns:
                    summary.exit_reason, summary.exit_code = "too_slow", EXIT_TOO_SLOW
                    summary.message = (
                        f"the loop cannot keep its period: {slow_steps} steps in a row each "
                        f"took longer than the period {period:g} s (at speed {summary.speed:g}, "
                        f"{period / summary.speed:.3g} wall s); lower --speed or raise --period"
                    )
                    break
                if lost_since is not None and finished - lost_since > cfg.lost_after:
                    summary.exit_reason, summary.exit_code = "process_lost", EXIT_PROCESS_LOST
                    summary.message = (
                        f"lost the process at {summary.io} for {finished - lost_since:.3g} s "
                        f"(--lost-after {cfg.lost_after:g}): {last_error}"
                    )
                    break
                # Skip deadlines that have already passed; the grid start + k*period stays.
                next_k = k + 1
                behind = math.floor((clock.now() - start) / period)
                if n_steps is not None:
                    behind = min(behind, n_steps)
                if behind > next_k:
                    summary.missed += behind - next_k
                    next_k = behind
                k = next_k
        except ProcessTooSlowError as exc:
            summary.exit_reason, summary.exit_code = "too_slow", EXIT_TOO_SLOW
            summary.message = f"{exc} (speed {summary.speed:g}); lower --speed or use a longer dt"
        except KeyboardInterrupt:
            self.request_stop("interrupted")
        finally:
            if self.stop_requested and summary.exit_code == EXIT_OK:
                summary.exit_reason = self._stop_reason or "stopped"
            summary.safe_stop_sent = self._safe_stop(start, k, last_setpoint)
        if summary.exit_code == EXIT_OK and not (reached and connected and summary.safe_stop_sent):
            # Exit 0 claims the process was controlled: a run that never reached it, or
            # ended without it, did not control it.
            summary.exit_code = EXIT_PROCESS_LOST
            if not reached:
                summary.exit_reason = "process_not_reached"
                summary.message = f"never reached the process at {summary.io}: {last_error}"
            else:
                summary.exit_reason = "process_lost"
                away = clock.now() - (lost_since if lost_since is not None else start)
                summary.message = (
                    f"the run ended without the process at {summary.io} (unreachable for the "
                    f"last {away:.3g} s): {last_error}"
                )

        summary.status_counts = counts
        summary.lateness_s = percentiles(lateness)
        summary.compute_s = percentiles(compute)
        summary.io_s = percentiles(io_times)
        summary.final_level_cm = last_level
        summary.final_setpoint_cm = last_setpoint
        summary.ise_cm2s = tracking.ise
        summary.ise_time_s = tracking.ise_time
        summary.tv_u_cm3s = tracking.tv_u
        summary.wall_s = time.perf_counter() - wall_start
        return summary

    def _control(
        self,
        row: dict[str, Any],
        sensor_ma: float,
        setpoint: float,
        setpoint_rate: float,
        held_inflow: float,
        sensor_failed: bool,
        tripped: bool,
        restart_pending: bool,
        *,
        dt: float,
        k: int = 0,
    ) -> tuple[str, float, float, bool, bool, bool]:
        """One step of the signal chain and the interlocks (``k``: the step's index on the
        grid, ``dt``: the time since the previous step that ran).

        Returns ``(status, inflow, valve_ma, sensor_failed, tripped, restart_pending)``.
        """
        cfg = self.config
        law = self.law
        if is_namur_failure(sensor_ma):
            if not sensor_failed:
                self.notify(
                    f"sensor fault: transmitter current {sensor_ma:.3f} mA is outside 3.6..21 mA "
                    "(NAMUR NE 43); valve closed until it returns"
                )
            row.update({"level_cm": math.nan, "u_law_cm3s": math.nan})
            return "sensor_fault", 0.0, SAFE_VALVE_MA, True, tripped, True
        if sensor_failed:
            self.notify(f"sensor signal back ({sensor_ma:.3f} mA); control resumes")
        # Inside 3.6..21 mA a reading slightly outside 4..20 mA is a saturated transmitter:
        # the level is clipped to the span before it reaches the law.
        level = min(max(self.transmitter.level(sensor_ma), 0.0), self.plant.H)
        row["level_cm"] = level
        if tripped and level < cfg.high_cm:
            tripped = False
            restart_pending = True
            self.notify(f"level {level:.2f} cm below the high limit; control resumes")
        elif not tripped and level >= cfg.high_high_cm:
            tripped = True
            self.notify(
                f"high-high: level {level:.2f} cm >= {cfg.high_high_cm:.2f} cm; valve closed "
                f"until it falls below {cfg.high_cm:.2f} cm"
            )
        if tripped:
            row.update({"u_law_cm3s": math.nan})
            return "high_high", 0.0, SAFE_VALVE_MA, False, True, True
        # What the law reads: the level, or the estimator's estimate from it (which starts
        # afresh from the reading whenever the law restarts).
        seen, compensation, feedback = level, None, self.feedback
        if feedback is not None:
            seen = feedback.sense(level, k, elapsed=dt, restart=restart_pending)
            compensation = feedback.compensation()
            row.update(feedback.row())
        if restart_pending:
            valve_open = held_inflow > law.output_limits[0]
            if cfg.start == "bumpless" or (cfg.start == "auto" and valve_open):
                law.bumpless(seen, setpoint, held_inflow, setpoint_rate)
            restart_pending = False
            dt = law.sample_time
        integral = law.integral
        inflow = law(seen, setpoint, setpoint_rate, dt=dt, compensation=compensation)
        step = law.last
        row.update({"u_law_cm3s": step.u_raw, "e_cm": step.e, "s": step.s, "integral": integral})
        if not step.finite:
            self.notify(f"law output {step.u_raw} is not finite; valve closed this step")
            if feedback is not None:
                feedback.reset()  # an estimate that gave it starts afresh at the next step
            return "nonfinite", 0.0, SAFE_VALVE_MA, False, False, False
        if feedback is not None:
            feedback.commit(inflow)
        valve_ma = position_to_current(self.valve.position(inflow))
        return "ok", inflow, valve_ma, False, False, False

    def _write(self, row: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.write(row)
        if self.keep_rows:
            self.rows.append(row)

    def _safe_stop(self, start: float, k: int, setpoint: float) -> bool:
        """Command the valve closed, log it, close the connection; True if the command went."""
        now = self.clock.now()
        status_note = "safe_stop"
        sent = False
        try:
            self.io.write_valve_ma(SAFE_VALVE_MA)
            sent = True
        except Exception as exc:  # whatever went wrong, the log must still be completed
            self.notify(f"could not command the valve closed at the end: {exc}")
        finally:
            self.io.close()
        self._write(
            {
                "k": k,
                "t_planned_s": now - start,
                "t_actual_s": now - start,
                "lateness_s": 0.0,
                "compute_s": 0.0,
                "io_s": 0.0,
                "setpoint_cm": setpoint,
                "u_cmd_cm3s": 0.0,
                "valve_x": 0.0,
                "valve_ma": SAFE_VALVE_MA,
                "valve_psi": current_to_pressure(SAFE_VALVE_MA),
                "status": status_note,
            }
        )
        return sent


def _print_stderr(message: str) -> None:
    print(f"smcjax tank: {message}", file=sys.stderr, flush=True)
