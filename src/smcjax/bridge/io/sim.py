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

from ..._spec.errors import ConfigError
from ..gains import TankParams
from ..signals import (
    SAFE_VALVE_MA,
    DaqChannel,
    EqualPercentageValve,
    LevelTransmitter,
    ValveLag,
    current_to_position,
)
from ..tank import level_from_volume, rk4_step, volume_from_level
from .base import ProcessIOError, ProcessTooSlowError

FAULT_KINDS = ("sensor", "inflow", "io")


@dataclass(frozen=True)
class Fault:
    """A fault active for start <= t < end (process time) [s].

    Attributes
    ----------
    kind : str
        ``sensor``: the transmitter reads ``value`` mA; ``inflow``: an extra ``value`` cm^3/s
        flows in; ``io``: the process does not answer.
    start, end : float
        The window [s]; ``end`` may be ``inf``.
    value : float
        The forced current [mA] or extra inflow [cm^3/s]; unused by ``io``.
    """

    kind: str
    start: float = 0.0
    end: float = math.inf
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"unknown fault kind {self.kind!r}; valid: {', '.join(FAULT_KINDS)}")
        if not self.end > self.start:
            raise ConfigError(f"fault window needs end > start, got {self.start}..{self.end}")

    def active(self, t: float) -> bool:
        """True while the fault is on at process time ``t``."""
        return self.start <= t < self.end


def parse_fault(spec: str) -> Fault:
    """Parse a ``--fault`` value: ``KIND[:VALUE]@START[:END]`` (times in process seconds).

    Examples: ``sensor:2.0@30:40`` (the transmitter reads 2 mA from 30 s to 40 s, a broken
    wire), ``sensor:22@30`` (a failed-high transmitter from 30 s on), ``inflow:300@50:80``
    (an extra 300 cm^3/s), ``io@60:62`` (the process unreachable for 2 s).
    """
    usage = (
        f"fault {spec!r} is not KIND[:VALUE]@START[:END]; kinds: sensor:MA, inflow:CM3S, io "
        "(e.g. sensor:2.0@30:40)"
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
    if kind in ("sensor", "inflow") and not value_text:
        raise ConfigError(usage)
    if not (math.isfinite(start) and math.isfinite(value)) or start < 0.0:
        raise ConfigError(usage)
    return Fault(kind=kind, start=start, end=end, value=value)


@dataclass(frozen=True)
class ProcessConfig:
    """The simulated rig's configuration.

    Attributes
    ----------
    plant : TankParams
        The tank, including its leak and the leak's opening time.
    level0 : float
        Initial level [cm].
    dt : float
        Internal integration step [s] (RK4 on the volume, the inflow held over a step).
    sensor_noise_ma : float
        Standard deviation of the transmitter's white noise [mA].
    daq_input : DaqChannel
        The analog input that reads the transmitter (12 bits over 0..24 mA: the range must
        reach past 21 mA, or a failed-high transmitter reads as a full tank).
    daq_output : DaqChannel
        The analog output that drives the I/P converter (12 bits over 0..20 mA).
    valve_tau : float
        Time constant of the valve's first-order lag [s].
    rangeability : float
        R_v of the equal-percentage trim; the valve passes F_in_max fully open.
    initial_valve_ma : float
        Valve command at power-up [mA] (4 mA: closed).
    seed : int or None
        Seed of the noise generator.
    faults : tuple of Fault
        Scheduled faults.
    """

    plant: TankParams = field(default_factory=TankParams)
    level0: float = 10.0
    dt: float = 0.01
    sensor_noise_ma: float = 0.005
    daq_input: DaqChannel = field(default_factory=lambda: DaqChannel(bits=12, high=24.0))
    daq_output: DaqChannel = field(default_factory=DaqChannel)
    valve_tau: float = 1.0
    rangeability: float = 50.0
    initial_valve_ma: float = SAFE_VALVE_MA
    seed: int | None = 0
    faults: tuple[Fault, ...] = ()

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
        if not 0.0 <= self.config.level0 <= plant.H:
            raise ConfigError(
                f"initial level {self.config.level0:g} cm is outside the tank, 0 to {plant.H:g} cm"
            )
        if not self.config.dt > 0.0:
            raise ConfigError(f"process dt must be > 0 s, got {self.config.dt}")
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
    dt: float = 0.01,
    sensor_noise_ma: float = 0.005,
    daq_bits: int = 12,
    valve_tau: float = 1.0,
    rangeability: float = 50.0,
    seed: int | None = 0,
    faults: Iterable[Fault] = (),
    initial_valve_ma: float = SAFE_VALVE_MA,
) -> ProcessConfig:
    """A :class:`ProcessConfig` from the command line's options (DAQ: 0..24 mA in, 0..20 out)."""
    return ProcessConfig(
        plant=plant,
        level0=level0,
        dt=dt,
        sensor_noise_ma=sensor_noise_ma,
        daq_input=DaqChannel(bits=daq_bits, low=0.0, high=24.0),
        daq_output=DaqChannel(bits=daq_bits, low=0.0, high=20.0),
        valve_tau=valve_tau,
        rangeability=rangeability,
        seed=seed,
        faults=tuple(faults),
        initial_valve_ma=initial_valve_ma,
    )
