"""The rig's signal chain: transmitter, DAQ, equal-percentage valve, I/P converter, valve lag.

Measurement path::

    level h [cm] --LT--> 4..20 mA over 0..H --DAQ AI--> counts --PC--> h_meas [cm]

Actuation path::

    u [cm^3/s] --inverse characteristic--> valve position x in [0, 1] --> 4..20 mA
        --DAQ AO--> I/P converter: 3..15 psi --> air-to-open actuator (first-order lag)
        --> stem position --equal-percentage characteristic--> inflow [cm^3/s]

Conventions (all configurable through the classes below):

* The level transmitter maps 0..H linearly onto 4..20 mA and, as NAMUR NE 43 transmitters
  do, saturates at 3.8 mA and 20.5 mA outside its span. A current at or below 3.6 mA or at
  or above 21 mA is a failure signal (wire break, transmitter fault), never a level.
* The DAQ quantises with ``bits`` over a full-scale range. The simulated rig's analog input
  is 12 bits over 0..24 mA: NAMUR's failed-high signal (>= 21 mA) must be inside the range,
  or the card clips it to 20 mA and it reads as a full tank (with a 250 ohm shunt: 0..6 V).
  Its analog output is 12 bits over 0..20 mA.
* The valve is air-to-open with an equal-percentage trim of rangeability R_v (default 50):
  flow = F_max R_v^(x - 1) for an open valve, 0 < x <= 1. This characteristic never reaches
  zero (at x -> 0 it gives F_max / R_v): the valve closes by seating the plug, so x = 0 is
  *closed*, with zero flow (tight shut-off). The inverse therefore sends a zero or negative
  command to x = 0, and a positive command below the smallest controllable flow F_max / R_v
  also to x = 0 (closed), since that flow cannot be throttled: the law's integral action sees
  the small deficit and raises the command above F_max / R_v if the level needs it.
* The I/P converter maps 4..20 mA onto 3..15 psi linearly; the actuator is bench-set to
  3..15 psi, so x = (p - 3) / 12 clipped to [0, 1]. 4 mA (or less: a dead loop) closes the
  valve, which is the safe position of an air-to-open valve.
* The actuator and stem follow the pneumatic signal with a first-order lag of time constant
  tau (default 1 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._spec.errors import ConfigError

#: Live-zero current loop: 4 mA at the bottom of the span, 20 mA at the top.
LOOP_LOW_MA = 4.0
LOOP_HIGH_MA = 20.0
#: NAMUR NE 43 failure thresholds: a current <= 3.6 mA or >= 21 mA is not a measurement.
NAMUR_FAIL_LOW_MA = 3.6
NAMUR_FAIL_HIGH_MA = 21.0
#: NAMUR NE 43 saturation of a healthy transmitter outside its span.
NAMUR_SATURATION_LOW_MA = 3.8
NAMUR_SATURATION_HIGH_MA = 20.5
#: The I/P converter's output range.
PSI_LOW = 3.0
PSI_HIGH = 15.0
#: The valve command that closes an air-to-open valve: the safe position.
SAFE_VALVE_MA = LOOP_LOW_MA
#: The top of the simulated rig's analog input [mA]: past NAMUR's failed-high 21 mA.
DAQ_INPUT_HIGH_MA = 24.0
#: The rangeability R_v of the rig's equal-percentage trim.
DEFAULT_RANGEABILITY = 50.0


def check_rangeability(value: float) -> float:
    """``value`` as R_v if it is a finite number > 1, the only equal-percentage trims.

    The one check of a valve's rangeability: the valve itself, the loop's inverse
    characteristic (:class:`~smcjax.bridge.LoopConfig`) and the simulated rig's valve
    (:class:`~smcjax.bridge.ProcessConfig`) use it.

    Raises
    ------
    ConfigError
        Not a finite number > 1.
    """
    if not (value > 1.0 and math.isfinite(value)):
        raise ConfigError(
            f"valve rangeability R_v (--rangeability) must be a finite number > 1, got {value}"
        )
    return float(value)


def check_valve_current(value: float, what: str) -> float:
    """``value`` if it is a valve command inside the 4-20 mA loop, else a ConfigError.

    4 mA closes the valve, 20 mA opens it fully; a command outside that range is not one the
    I/P converter is specified for. ``what`` names the quantity in the one-line message.
    """
    if not LOOP_LOW_MA <= value <= LOOP_HIGH_MA:
        raise ConfigError(
            f"{what} must be {LOOP_LOW_MA:g} to {LOOP_HIGH_MA:g} mA ({LOOP_LOW_MA:g}: closed, "
            f"{LOOP_HIGH_MA:g}: fully open), got {value}"
        )
    return float(value)


def is_namur_failure(current_ma: float) -> bool:
    """True for a failure signal: <= 3.6 mA, >= 21 mA (NAMUR NE 43), or not a number."""
    if not math.isfinite(current_ma):
        return True
    return current_ma <= NAMUR_FAIL_LOW_MA or current_ma >= NAMUR_FAIL_HIGH_MA


@dataclass(frozen=True)
class LevelTransmitter:
    """A 4-20 mA level transmitter over the span 0..``span_cm``.

    Attributes
    ----------
    span_cm : float
        The level at 20 mA (the tank's height H).
    """

    span_cm: float

    def __post_init__(self) -> None:
        if not self.span_cm > 0.0:
            raise ConfigError(f"transmitter span must be > 0 cm, got {self.span_cm}")

    def current(self, level_cm: float) -> float:
        """The loop current for a level, saturated at 3.8 / 20.5 mA outside the span [mA]."""
        ma = LOOP_LOW_MA + (LOOP_HIGH_MA - LOOP_LOW_MA) * level_cm / self.span_cm
        return min(max(ma, NAMUR_SATURATION_LOW_MA), NAMUR_SATURATION_HIGH_MA)

    def level(self, current_ma: float) -> float:
        """The level a current stands for [cm] (no clipping: check failures first)."""
        return (current_ma - LOOP_LOW_MA) / (LOOP_HIGH_MA - LOOP_LOW_MA) * self.span_cm


@dataclass(frozen=True)
class DaqChannel:
    """A DAQ channel that quantises a signal to ``bits`` over ``[low, high]``.

    Attributes
    ----------
    bits : int
        Resolution (12 by default; 0 means an ideal, unquantised channel).
    low, high : float
        Full-scale range in the signal's unit (mA by default: 0..20 mA).
    """

    bits: int = 12
    low: float = 0.0
    high: float = 20.0

    def __post_init__(self) -> None:
        if self.bits < 0 or self.bits > 32:
            raise ConfigError(
                f"DAQ resolution (--daq-bits) must be 0 (ideal) to 32 bits, got {self.bits}"
            )
        if not self.high > self.low:
            raise ConfigError(f"DAQ range needs high > low, got [{self.low}, {self.high}]")

    @property
    def lsb(self) -> float:
        """One count, in the signal's unit (0 for an ideal channel)."""
        return 0.0 if self.bits == 0 else (self.high - self.low) / (2**self.bits - 1)

    def counts(self, value: float) -> int:
        """The code the converter returns for ``value``: round to nearest, clipped to range."""
        full = 2**self.bits - 1
        code = round((value - self.low) / (self.high - self.low) * full)
        return min(max(code, 0), full)

    def quantise(self, value: float) -> float:
        """``value`` as the channel reproduces it (clipped to range, rounded to one LSB)."""
        if not math.isfinite(value):
            return value
        if self.bits == 0:
            return min(max(value, self.low), self.high)
        return self.low + self.counts(value) * self.lsb


@dataclass(frozen=True)
class EqualPercentageValve:
    """An air-to-open equal-percentage control valve with tight shut-off.

    Attributes
    ----------
    max_flow : float
        Flow at x = 1 [cm^3/s] (the tank's F_in_max).
    rangeability : float
        R_v > 1: flow = max_flow R_v^(x - 1) for 0 < x <= 1, and 0 at x = 0.
    """

    max_flow: float
    rangeability: float = DEFAULT_RANGEABILITY

    def __post_init__(self) -> None:
        if not self.max_flow > 0.0:
            raise ConfigError(f"valve max flow must be > 0, got {self.max_flow}")
        check_rangeability(self.rangeability)

    @property
    def min_controllable_flow(self) -> float:
        """F_max / R_v, the smallest flow the open valve can pass [cm^3/s]."""
        return self.max_flow / self.rangeability

    def flow(self, position: float) -> float:
        """Flow through the valve at stem position x (clipped to [0, 1]) [cm^3/s]."""
        x = min(max(position, 0.0), 1.0)
        if x <= 0.0:
            return 0.0
        return self.max_flow * self.rangeability ** (x - 1.0)

    def position(self, flow: float) -> float:
        """The inverse characteristic: the position that passes ``flow``.

        x = 1 + ln(flow / F_max) / ln(R_v) for F_max / R_v <= flow <= F_max; flows above
        F_max give x = 1; a non-positive flow, or one below F_max / R_v, closes the valve
        (x = 0), see the module docstring. A non-finite flow also gives x = 0.
        """
        if not math.isfinite(flow) or flow < self.min_controllable_flow:
            return 0.0
        if flow >= self.max_flow:
            return 1.0
        return 1.0 + math.log(flow / self.max_flow) / math.log(self.rangeability)


def position_to_current(position: float) -> float:
    """Valve position command x in [0, 1] to the 4-20 mA output current [mA]."""
    x = min(max(position, 0.0), 1.0) if math.isfinite(position) else 0.0
    return LOOP_LOW_MA + (LOOP_HIGH_MA - LOOP_LOW_MA) * x


def current_to_pressure(current_ma: float) -> float:
    """The I/P converter: 4-20 mA to 3-15 psi, linear, never below 0 psi [psi]."""
    if not math.isfinite(current_ma):
        return 0.0
    fraction = (current_ma - LOOP_LOW_MA) / (LOOP_HIGH_MA - LOOP_LOW_MA)
    psi = PSI_LOW + (PSI_HIGH - PSI_LOW) * fraction
    return max(psi, 0.0)


def pressure_to_position(pressure_psi: float) -> float:
    """An air-to-open actuator bench-set to 3-15 psi: x = (p - 3) / 12 in [0, 1]."""
    x = (pressure_psi - PSI_LOW) / (PSI_HIGH - PSI_LOW)
    return min(max(x, 0.0), 1.0)


def current_to_position(current_ma: float) -> float:
    """Output current to the stem position it asks for, through the I/P converter."""
    return pressure_to_position(current_to_pressure(current_ma))


@dataclass
class ValveLag:
    """First-order lag of the actuator and stem: tau x' = x_cmd - x.

    Integrated exactly for a command held over each step, so it is stable for any step.

    Attributes
    ----------
    tau : float
        Time constant [s]; 0 makes the valve follow its command instantly.
    position : float
        The current stem position in [0, 1].
    """

    tau: float = 1.0
    position: float = 0.0

    def __post_init__(self) -> None:
        if not self.tau >= 0.0:
            raise ConfigError(f"valve time constant must be >= 0 s, got {self.tau}")

    def advance(self, command: float, dt: float) -> float:
        """Move the stem towards ``command`` for ``dt`` seconds and return its position."""
        if self.tau == 0.0:
            self.position = command
        else:
            self.position = command + (self.position - command) * math.exp(-dt / self.tau)
        return self.position
