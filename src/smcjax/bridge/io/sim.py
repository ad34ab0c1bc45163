"""The simulated rig: the conical tank behind its transmitter, DAQ card and valve.

:class:`SimProcess` is what the real-time loop controls with ``--io sim`` and what
``smcjax tank serve`` exposes over Modbus TCP. It advances its own simulated time when asked
(:meth:`SimProcess.advance_to`), integrating the tank (5.4)-(5.6) in its volume with classic
RK4 steps of its internal ``dt`` and the valve's stem lag, with the valve's inflow held
between steps. Beyond the JAX model it has what a rig has:

* the tank overflows at h = H (the volume is capped there and the excess spills);
* the level transmitter adds Gaussian noise and the DAQ card quantises both directions;
* a leak (coefficient ``plant.leak``) that opens at ``plant.leak_start``;
* injectable faults (:class:`Fault`) for tests and drills: a forced transmitter current (a
  broken wire reads ~0 mA, a failed transmitter >= 21 mA), an extra inflow (a second feed
  that can overflow the tank whatever the valve does), and an unreachable process (``io``,
  every read and write fails, as a dead DAQ or network would).

:class:`SimIO` connects a :class:`SimProcess` to the loop in the same Python process, with
the process's time taken from the loop's clock.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any

from ..._spec.errors import ConfigError
from ..._spec.text import quoted
from ..gains import TankParams
from ..signals import (
    DAQ_INPUT_HIGH_MA,
    DEFAULT_RANGEABILITY,
    LOOP_HIGH_MA,
    SAFE_VALVE_MA,
    DaqChannel,
    EqualPercentageValve,
    LevelTransmitter,
    ValveLag,
    check_rangeability,
    check_valve_current,
    current_to_position,
)
from ..tank import level_from_volume, rk4_step, volume_from_level
from .base import ProcessIOError, ProcessTooSlowError

FAULT_KINDS = ("sensor", "inflow", "io")
#: The currents a forced transmitter reading may take [mA]: the simulated DAQ input's range,
#: from 0 mA (a broken wire) to past NAMUR's failed-high 21 mA.
SENSOR_FAULT_RANGE_MA = (0.0, DAQ_INPUT_HIGH_MA)
#: The leak a rig opens when no coefficient is given, as a fraction of ``discharge``.
DEFAULT_LEAK_FRACTION = 0.2


@dataclass(frozen=True)
class Fault:
    """A fault active for start <= t < end (process time) [s].

    Attributes
    ----------
    kind : str
        ``sensor``: the transmitter reads ``value`` mA; ``inflow``: an extra ``value`` cm^3/s
        flows in; ``io``: the process does not answer.
    start, end : float
        The window [s]: 0 <= start < end; ``end`` may be ``inf``.
    value : float
        The forced current, :data:`SENSOR_FAULT_RANGE_MA` [mA], or the extra inflow, >= 0
        [cm^3/s]; unused by ``io``.
    """

    kind: str
    start: float = 0.0
    end: float = math.inf
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(
                f"unknown fault kind {quoted(self.kind)}; valid: {', '.join(FAULT_KINDS)}"
            )
        if not (self.start >= 0.0 and math.isfinite(self.start)):
            raise ConfigError(f"fault start must be a finite time >= 0 s, got {self.start}")
        if not self.end > self.start:
            raise ConfigError(f"fault window needs end > start, got {self.start}..{self.end}")
        low, high = SENSOR_FAULT_RANGE_MA
        if self.kind == "sensor" and not low <= self.value <= high:
            raise ConfigError(
                f"a sensor fault's current must be {low:g} to {high:g} mA (<= 3.6 or >= 21: a "
                f"NAMUR failure signal), got {self.value}"
            )
        if self.kind == "inflow" and not (self.value >= 0.0 and math.isfinite(self.value)):
            raise ConfigError(
                f"an inflow fault's extra inflow must be a finite number >= 0 cm^3/s, "
                f"got {self.value}"
            )

    def active(self, t: float) -> bool:
        """True while the fault is on at process time ``t``."""
        return self.start <= t < self.end


def parse_fault(spec: str) -> Fault:
    """Parse a ``--fault`` value: ``KIND[:VALUE]@START[:END]`` (times in process seconds).

    Examples: ``sensor:2.0@30:40`` (the transmitter reads 2 mA from 30 s to 40 s, a broken
    wire), ``sensor:22@30`` (a failed-high transmitter from 30 s on), ``inflow:300@50:80``
    (an extra 300 cm^3/s), ``io@60:62`` (the process unreachable for 2 s). A value or window
    that :class:`Fault` refuses is refused with the spec quoted.
    """
    usage = (
        f"--fault {quoted(spec)} is not KIND[:VALUE]@START[:END]; kinds: sensor:MA, "
        "inflow:CM3S, io (e.g. sensor:2.0@30:40)"
    )
    head, at, window = spec.partition("@")
    if not at:
        raise ConfigError(usage)
    kind, _, value_text = head.partition(":")
    start_text, _, end_text = window.partition(":")
    try:
        start = float(start_text)
        end = float(end_text) if end_text else math.inf
        value = float(value_text) if value_text else 0.0
    except ValueError:
        raise ConfigError(usage) from None
    if kind in FAULT_KINDS and (kind == "io") == bool(value_text):
        raise ConfigError(usage)  # sensor and inflow need a value, io takes none
    try:
        return Fault(kind=kind, start=start, end=end, value=value)
    except ConfigError as err:
        raise ConfigError(f"--fault {quoted(spec)}: {err}") from None


def with_leak(
    plant: TankParams, *, coefficient: float | None = None, start: float | None = None
) -> TankParams:
    """The tank with a leak, outflow ``coefficient`` sqrt(h) cm^3/s, open from ``start`` [s].

    The one rule for a leak asked for without all its values (``--leak``, ``--leak-at``, the
    served rig's FAULT_LEAK register): the coefficient defaults to the plant's own leak, else
    :data:`DEFAULT_LEAK_FRACTION` times its ``discharge``; the start to the plant's
    ``leak_start``.

    Raises
    ------
    ConfigError
        A coefficient or a start that is not a finite number >= 0.
    """
    if coefficient is not None and not (coefficient >= 0.0 and math.isfinite(coefficient)):
        raise ConfigError(
            f"leak coefficient (--leak) must be a finite number >= 0, got {coefficient}"
        )
    if start is not None and not (start >= 0.0 and math.isfinite(start)):
        raise ConfigError(
            f"leak opening time (--leak-at) must be a finite time >= 0 s, got {start}"
        )
    if coefficient is None:
        coefficient = plant.leak if plant.leak > 0.0 else DEFAULT_LEAK_FRACTION * plant.discharge
    return replace(
        plant, leak=coefficient, leak_start=plant.leak_start if start is None else start
    )


def _finite_at_least_zero(value: float, what: str, unit: str) -> None:
    if not (value >= 0.0 and math.isfinite(value)):
        raise ConfigError(f"{what} must be a finite number >= 0 {unit}, got {value}")


@dataclass(frozen=True)
class ProcessConfig:
    """The simulated rig's configuration, validated when made.

    Attributes
    ----------
    plant : TankParams
        The tank, including its leak and the leak's opening time.
    level0 : float
        Initial level [cm], 0 to H.
    dt : float
        Internal integration step [s] (RK4 on the volume, the inflow held over a step), > 0.
    sensor_noise_ma : float
        Standard deviation of the transmitter's white noise [mA], >= 0.
    daq_input : DaqChannel
        The analog input that reads the transmitter (12 bits over 0..24 mA: the range must
        reach past 21 mA, or a failed-high transmitter reads as a full tank).
    daq_output : DaqChannel
        The analog output that drives the I/P converter (12 bits over 0..20 mA).
    valve_tau : float
        Time constant of the valve's first-order lag [s], >= 0 (0: no lag).
    rangeability : float
        R_v > 1 of the equal-percentage trim; the valve passes F_in_max fully open.
    initial_valve_ma : float
        Valve command at power-up [mA], 4 (closed) to 20.
    seed : int or None
        Seed of the noise generator.
    faults : tuple of Fault
        Scheduled faults.

    Raises
    ------
    ConfigError
        A value outside the range given above (one line naming it, and its ``tank run``
        option where it has one).
    """

    plant: TankParams = field(default_factory=TankParams)
    level0: float = 10.0
    dt: float = 0.01
    sensor_noise_ma: float = 0.005
    daq_input: DaqChannel = field(
        default_factory=lambda: DaqChannel(bits=12, high=DAQ_INPUT_HIGH_MA)
    )
    daq_output: DaqChannel = field(default_factory=DaqChannel)
    valve_tau: float = 1.0
    rangeability: float = DEFAULT_RANGEABILITY
    initial_valve_ma: float = SAFE_VALVE_MA
    seed: int | None = 0
    faults: tuple[Fault, ...] = ()

    def __post_init__(self) -> None:
        height = self.plant.H
        if not 0.0 <= self.level0 <= height:
            raise ConfigError(
                f"initial level (--level0) {self.level0:g} cm is outside the tank, "
                f"0 to {height:g} cm"
            )
        if not (self.dt > 0.0 and math.isfinite(self.dt)):
            raise ConfigError(f"the rig's dt must be a finite number > 0 s, got {self.dt}")
        _finite_at_least_zero(self.sensor_noise_ma, "transmitter noise (--noise)", "mA")
        _finite_at_least_zero(self.valve_tau, "valve time constant (--valve-tau)", "s")
        check_rangeability(self.rangeability)
        check_valve_current(self.initial_valve_ma, "the valve command at power-up (--valve0)")

    def ideal(self) -> ProcessConfig:
        """The same rig with an ideal sensor, DAQ and valve (no noise, quantisation or lag)."""
        return replace(
            self,
            sensor_noise_ma=0.0,
            daq_input=DaqChannel(bits=0, low=0.0, high=25.0),
            daq_output=DaqChannel(bits=0, low=0.0, high=25.0),
            valve_tau=0.0,
        )


class SimProcess:
    """The simulated conical-tank rig (see the module docstring).

    Parameters
    ----------
    config : ProcessConfig
        The rig.

    Attributes
    ----------
    time : float
        Process time [s].
    volume : float
        Water in the tank [cm^3].
    valve_command_ma : float
        The last valve command received, after the DAQ output's quantisation [mA].
    overflowed : bool
        The tank has overflowed at least once.
    """

    def __init__(self, config: ProcessConfig | None = None) -> None:
        self.config = config if config is not None else ProcessConfig()
        plant = self.config.plant
        self.transmitter = LevelTransmitter(span_cm=plant.H)
        self.valve = EqualPercentageValve(plant.F_in_max, self.config.rangeability)
        self.time = 0.0
        self.volume = volume_from_level(self.config.level0, plant)
        self._volume_full = volume_from_level(plant.H, plant)
        self.valve_command_ma = self.config.daq_output.quantise(self.config.initial_valve_ma)
        self.lag = ValveLag(tau=self.config.valve_tau)
        self.lag.position = current_to_position(self.valve_command_ma)
        self.faults: list[Fault] = list(self.config.faults)
        self.overflowed = False
        self.updates = 0
        self._rng = random.Random(self.config.seed)

    # ----------------------------------------------------------------- state
    @property
    def level(self) -> float:
        """True level [cm]."""
        return level_from_volume(self.volume, self.config.plant)

    @property
    def valve_position(self) -> float:
        """Stem position in [0, 1] (0 closed)."""
        return self.lag.position

    @property
    def valve_flow(self) -> float:
        """Inflow through the valve now [cm^3/s]."""
        return self.valve.flow(self.lag.position)

    def active_faults(self, t: float | None = None) -> list[Fault]:
        """The faults active at ``t`` (default: now)."""
        now = self.time if t is None else t
        return [fault for fault in self.faults if fault.active(now)]

    def fault_value(self, kind: str, t: float | None = None) -> float | None:
        """The value of the first active fault of ``kind``, or None."""
        for fault in self.active_faults(t):
            if fault.kind == kind:
                return fault.value
        return None

    def leak_open(self, t: float | None = None) -> bool:
        """The leak is flowing at ``t`` (default: now)."""
        plant = self.config.plant
        return plant.leak > 0.0 and (self.time if t is None else t) >= plant.leak_start

    def reachable(self, t: float | None = None) -> bool:
        """False while an ``io`` fault is active."""
        return self.fault_value("io", t) is None

    # -------------------------------------------------------------- dynamics
    def advance_to(self, t: float, *, wall_deadline: float = math.inf) -> bool:
        """Integrate the rig from its current time up to ``t`` (no-op if ``t`` is not later).

        Stops early, returning False, once ``time.perf_counter()`` passes ``wall_deadline``
        (checked every step); True when the rig reached ``t``.
        """
        plant = self.config.plant
        dt = self.config.dt
        command = current_to_position(self.valve_command_ma)
        while self.time < t:
            if time.perf_counter() > wall_deadline:
                return False
            h = min(dt, t - self.time)
            if h <= 1e-12:
                self.time = t
                break
            # Valve and extra inflow are held over the step: the stem moves first, then the
            # tank integrates with the flow through the new opening.
            position = self.lag.advance(command, h)
            extra = self.fault_value("inflow") or 0.0
            inflow = self.valve.flow(position) + extra
            # rk4_step clips its inflow to [0, F_in_max] (the JAX plant's pump range); an extra
            # feed is outside that pump, so it is added as a separate, unclipped flow.
            volume = rk4_step(self.time, self.volume, min(inflow, plant.F_in_max), h, plant)
            volume += max(inflow - plant.F_in_max, 0.0) * h
            if volume >= self._volume_full:
                volume = self._volume_full
                self.overflowed = True
            self.volume = max(volume, 0.0)
            self.time += h
            self.updates += 1
        return True

    # ----------------------------------------------------------------- I/O
    def sensor_current(self) -> float:
        """The transmitter current as the DAQ input reads it now [mA]."""
        forced = self.fault_value("sensor")
        if forced is not None:
            ma = forced
        else:
            ma = self.transmitter.current(self.level)
            if self.config.sensor_noise_ma > 0.0:
                ma += self._rng.gauss(0.0, self.config.sensor_noise_ma)
        return self.config.daq_input.quantise(ma)

    def command_valve(self, current_ma: float) -> None:
        """Apply a valve command [mA] from now on (through the DAQ output's quantisation)."""
        if not math.isfinite(current_ma):
            current_ma = SAFE_VALVE_MA
        self.valve_command_ma = self.config.daq_output.quantise(current_ma)


class SimIO:
    """:class:`ProcessIO` for a :class:`SimProcess` in the same Python process.

    Every call first integrates the rig up to the clock's time. A rig that cannot do that
    within ``max_wall_s`` wall seconds (its dt too small for the clock's ``--speed``: the
    process time to integrate grows with every call, and the run would spin forever) raises
    :class:`ProcessTooSlowError` once; from then on the rig's time stands still, so that the
    loop can still command the valve closed.

    Parameters
    ----------
    process : SimProcess
        The rig.
    clock : callable
        Returns the process time [s]; the loop's clock, so ``--speed`` applies to both.
    max_wall_s : float, optional
        The longest one call may integrate [wall s] (1).
    """

    def __init__(
        self, process: SimProcess, clock: Callable[[], float], *, max_wall_s: float = 1.0
    ) -> None:
        self.process = process
        self.clock = clock
        self.max_wall_s = float(max_wall_s)
        self.description = "sim"
        self.stalled = False

    def _now(self) -> float:
        t = self.clock()
        if not self.stalled:
            behind = t - self.process.time
            deadline = time.perf_counter() + self.max_wall_s
            if not self.process.advance_to(t, wall_deadline=deadline):
                self.stalled = True
                raise ProcessTooSlowError(
                    f"the simulated rig cannot keep up: {behind:.3g} s of process time at "
                    f"dt = {self.process.config.dt:g} s took over {self.max_wall_s:g} wall s "
                    "to integrate"
                )
        if not self.process.reachable():
            raise ProcessIOError("the simulated process does not answer (injected io fault)")
        return t

    def connect(self) -> None:
        self._now()

    def read_sensor_ma(self) -> float:
        self._now()
        return self.process.sensor_current()

    def read_valve_ma(self) -> float:
        self._now()
        return self.process.valve_command_ma

    def write_valve_ma(self, current_ma: float) -> None:
        self._now()
        self.process.command_valve(current_ma)

    def close(self) -> None:
        return None


def process_config_for(
    plant: TankParams,
    *,
    level0: float,
    daq_bits: int | None = None,
    leak: float | None = None,
    leak_start: float | None = None,
    faults: Iterable[Fault] = (),
    **options: Any,
) -> ProcessConfig:
    """A :class:`ProcessConfig` from the command line's rig options (``--level0`` ...).

    An option given as None takes the :class:`ProcessConfig` default.

    Parameters
    ----------
    plant : TankParams
        The simulated tank.
    level0 : float
        Initial level [cm].
    daq_bits : int, optional
        Resolution of both DAQ channels (input 0..24 mA, output 0..20 mA); default 12.
    leak, leak_start : float, optional
        Open a leak (:func:`with_leak`) when either is given.
    faults : iterable of Fault
        Scheduled faults.
    **options
        The other :class:`ProcessConfig` fields: ``dt``, ``sensor_noise_ma``,
        ``valve_tau``, ``rangeability``, ``initial_valve_ma``, ``seed``.
    """
    given = {name: value for name, value in options.items() if value is not None}
    if daq_bits is not None:
        given["daq_input"] = DaqChannel(bits=daq_bits, low=0.0, high=DAQ_INPUT_HIGH_MA)
        given["daq_output"] = DaqChannel(bits=daq_bits, low=0.0, high=LOOP_HIGH_MA)
    if leak is not None or leak_start is not None:
        plant = with_leak(plant, coefficient=leak, start=leak_start)
    return ProcessConfig(plant=plant, level0=level0, faults=tuple(faults), **given)
