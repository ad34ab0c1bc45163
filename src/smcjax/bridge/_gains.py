"""Load and validate a gains file written by ``smcjax tune`` (schema ``smcjax.gains/1``).

The bridge only runs the conical tank under the PI-type sliding-mode law of the thesis's
chapter 5, so a file for any other plant or controller is refused. Every refusal is a
:class:`smcjax._errors.ConfigError` whose message is one line naming the problem and, where
there is a fixed set, the valid choices.

The file's ``gains`` object holds the tuned gains; ``scenario`` is the scenario they were
tuned on and supplies the tank's parameters, the law's settings, the reference and the
sample time. ``scenario`` and each of its sections may be left out, in which case the
documented defaults below apply (Table 5.1 and the thesis's chapter 5 settings).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._errors import ConfigError

SCHEMA = "smcjax.gains/1"
PLANT_NAME = "conical_tank"
CONTROLLER_NAME = "pi_smc"
GAIN_NAMES = ("Kp", "Ki", "k", "ksc")
SWITCHING_NAMES = ("sign", "sat", "tanh")
REFERENCE_KINDS = ("constant", "step")


@dataclass(frozen=True)
class TankParams:
    """The conical tank's parameters, in cm and s (Table 5.1).

    Attributes
    ----------
    R : float
        Top radius of the cone [cm].
    H : float
        Height of the cone [cm]; the level transmitter spans 0..H.
    discharge : float
        Outflow coefficient: F_out = discharge * sqrt(h) [cm^3/s, h in cm] (5.5).
    F_in_max : float
        Largest inflow, the valve fully open [cm^3/s]. The default 111.111 is Table 5.1's
        400 LPH.
    leak : float
        Coefficient of an extra outflow leak * sqrt(h) [cm^3/s] that opens at ``leak_start``.
    leak_start : float
        Time the leak opens [s].
    """

    R: float = 17.5
    H: float = 70.0
    discharge: float = 55.0
    F_in_max: float = 400.0 * 1000.0 / 3600.0
    leak: float = 0.0
    leak_start: float = 0.0

    @property
    def max_holdable_level(self) -> float:
        """The highest level the largest inflow can hold, min(H, (F_in_max/discharge)^2)."""
        return min(self.H, (self.F_in_max / self.discharge) ** 2)


@dataclass(frozen=True)
class PiSmcGains:
    """Gains of the PI-type sliding-mode law (5.8)-(5.9): s = Kp e + Ki I, k and ksc of (3.16)."""

    Kp: float
    Ki: float
    k: float
    ksc: float

    def as_dict(self) -> dict[str, float]:
        """The gains as a plain dict, in the order of :data:`GAIN_NAMES`."""
        return {name: getattr(self, name) for name in GAIN_NAMES}


@dataclass(frozen=True)
class PiSmcSettings:
    """The law's static settings.

    Attributes
    ----------
    alpha : float
        Exponent of the power-rate term ksc |s|^alpha sw(s) of (3.16), in [0, 2].
    switching : str
        ``sign``, ``sat`` or ``tanh``: sw(s) = sign(s), clip(s/phi, -1, 1) or tanh(s/phi).
    boundary : float
        Boundary-layer width phi (> 0; unused by ``sign``).
    u_limit : float or None
        Optional symmetric limit |u| <= u_limit intersected with the tank's [0, F_in_max].
    """

    alpha: float = 0.5
    switching: str = "sat"
    boundary: float = 0.05
    u_limit: float | None = None


@dataclass(frozen=True)
class Reference:
    """The level set-point h_d(t) [cm]: constant, or a step from ``initial`` to ``final``.

    A step takes its final value at t >= time, as the JAX core does.
    """

    kind: str = "constant"
    value: float = 0.0
    initial: float = 0.0
    final: float = 0.0
    time: float = 0.0

    @staticmethod
    def constant(value: float) -> Reference:
        """A constant set-point ``value`` [cm]."""
        return Reference(kind="constant", value=float(value))

    def __call__(self, t: float) -> tuple[float, float]:
        """``(h_d(t), h_d'(t))``; the rate is zero for both kinds (the step's jump enters e)."""
        if self.kind == "step":
            return (self.initial if t < self.time else self.final), 0.0
        return self.value, 0.0

    def levels(self) -> tuple[float, ...]:
        """Every level the reference takes, for the reachability check."""
        if self.kind == "step":
            return (self.initial, self.final)
        return (self.value,)


@dataclass(frozen=True)
class SimulationSettings:
    """The scenario's ``[simulation]`` values the bridge uses.

    Attributes
    ----------
    t1 : float
        Scenario length [s]; the default ``tank run --duration``.
    dt : float
        Integration step [s] of the plant between samples.
    x0 : float
        Initial level [cm] (the scenario's ``x0`` is in display coordinates, the level).
    sample_time : float
        Controller sample time Ts [s]; the default ``tank run --period``. Ts = m dt, m integer.
        A scenario without one (continuous mode) is sampled every dt.
    mode : str
        The scenario's mode (``continuous`` or ``sampled``); the bridge always samples.
    """

    t1: float = 200.0
    dt: float = 0.01
    x0: float = 10.0
    sample_time: float = 0.1
    mode: str = "sampled"

    @property
    def substeps(self) -> int:
        """m = Ts / dt, the number of plant steps per controller sample."""
        return round(self.sample_time / self.dt)


@dataclass(frozen=True)
class GainsFile:
    """A validated gains file: the tuned gains and the scenario they were tuned on."""

    gains: PiSmcGains
    settings: PiSmcSettings = field(default_factory=PiSmcSettings)
    plant: TankParams = field(default_factory=TankParams)
    reference: Reference = field(default_factory=Reference)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    source: str = "GAINS.json"
    metadata: dict[str, Any] = field(default_factory=dict)


def load_gains(path: str | Path) -> GainsFile:
    """Read and validate a gains file.

    Parameters
    ----------
    path : str or Path
        The ``GAINS.json`` written by ``smcjax tune``.

    Returns
    -------
    GainsFile

    Raises
    ------
    ConfigError
        The file is missing, not JSON, or not a valid ``smcjax.gains/1`` file for the
        conical tank under ``pi_smc``.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such gains file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{source}: cannot read the gains file ({exc})") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{source}: not a JSON file ({exc.msg} at line {exc.lineno} column {exc.colno}); "
            f"expected a {SCHEMA} gains file"
        ) from None
    return parse_gains(document, source=source)


def parse_gains(document: Any, *, source: str = "GAINS.json") -> GainsFile:
    """Validate an already parsed gains document (see :func:`load_gains`)."""
    if not isinstance(document, dict):
        raise ConfigError(f"{source}: expected a JSON object with schema {SCHEMA!r}")
    schema = document.get("schema")
    if schema != SCHEMA:
        shown = "missing" if schema is None else repr(schema)
        raise ConfigError(f"{source}: schema is {shown}; valid: {SCHEMA!r}")

    scenario = _section(document, "scenario", source, "")
    plant_section = _section(scenario, "plant", source, "scenario.")
    plant_name = plant_section.get("name", PLANT_NAME)
    if plant_name != PLANT_NAME:
        raise ConfigError(
            f"{source}: plant {plant_name!r} is not supported by the tank bridge; "
            f"valid: {PLANT_NAME}"
        )
    controller_section = _section(scenario, "controller", source, "scenario.")
    for where, name in (
        ("controller", document.get("controller")),
        ("scenario.controller.name", controller_section.get("name", CONTROLLER_NAME)),
    ):
        if name != CONTROLLER_NAME:
            shown = "missing" if name is None else repr(name)
            raise ConfigError(
                f"{source}: {where} is {shown}, not supported by the tank bridge; "
                f"valid: {CONTROLLER_NAME}"
            )

    gains = _parse_gains_object(document.get("gains"), source)
    plant = _parse_plant(plant_section, source)
    settings = _parse_settings(controller_section, source)
    reference = _parse_reference(_section(scenario, "reference", source, "scenario."), source)
    simulation = _parse_simulation(_section(scenario, "simulation", source, "scenario."), source)
    metadata = {
        key: document[key]
        for key in ("smcjax_version", "cost", "objective", "algorithm", "seed")
        if key in document
    }
    return GainsFile(
        gains=gains,
        settings=settings,
        plant=plant,
        reference=reference,
        simulation=simulation,
        source=source,
        metadata=metadata,
    )


def check_setpoint(level: float, plant: TankParams, *, what: str = "setpoint") -> float:
    """Refuse a set-point the tank cannot hold.

    A level below 0, above H, or above (F_in_max/discharge)^2 (the level at which the full
    inflow equals the outflow, (5.5)) can never be reached; the message gives the reachable
    range.

    Returns
    -------
    float
        ``level`` as a float.
    """
    value = float(level)
    limit = plant.max_holdable_level
    reachable = f"reachable: 0 to {limit:.4g} cm"
    if not math.isfinite(value):
        raise ConfigError(f"{what} {level} cm is not a finite number; {reachable}")
    if value < 0.0:
        raise ConfigError(f"{what} {value:g} cm is below an empty tank; {reachable}")
    if value > plant.H:
        raise ConfigError(f"{what} {value:g} cm is above the tank's height H; {reachable}")
    if value > limit:
        raise ConfigError(
            f"{what} {value:g} cm is above the level the maximum inflow can hold, "
            f"(F_in_max/discharge)^2 = {limit:.4g} cm; {reachable}"
        )
    return value


def _section(parent: dict, key: str, source: str, prefix: str) -> dict:
    value = parent.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{source}: {prefix}{key} must be an object, got {type(value).__name__}")
    return value


def _number(value: Any, what: str, source: str) -> float:
    """A finite float; bools and strings are refused."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{source}: {what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{source}: {what} is {value!r}, not a finite number")
    return number


def _parse_gains_object(gains: Any, source: str) -> PiSmcGains:
    expected = ", ".join(GAIN_NAMES)
    if not isinstance(gains, dict):
        raise ConfigError(f"{source}: missing gains; expected an object with {expected}")
    missing = [name for name in GAIN_NAMES if name not in gains]
    if missing:
        raise ConfigError(f"{source}: missing gains {', '.join(missing)}; expected {expected}")
    unknown = sorted(set(gains) - set(GAIN_NAMES))
    if unknown:
        raise ConfigError(
            f"{source}: unknown gains {', '.join(unknown)} for pi_smc; valid: {expected}"
        )
    values = {}
    for name in GAIN_NAMES:
        value = gains[name]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{source}: gain {name} must be a number, got {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise ConfigError(
                f"{source}: gain {name} is {number}, not finite; every gain of {expected} "
                "must be a finite number"
            )
        values[name] = number
    # Kp divides the law (5.9); the other gains must be >= 0 for the reaching law (3.16) to
    # pull s towards zero and for the bumpless start's map to be monotone.
    if values["Kp"] <= 0.0:
        raise ConfigError(f"{source}: gain Kp must be > 0, got {values['Kp']:g}")
    for name in ("Ki", "k", "ksc"):
        if values[name] < 0.0:
            raise ConfigError(f"{source}: gain {name} must be >= 0, got {values[name]:g}")
    return PiSmcGains(**values)


_PLANT_KEYS = ("R", "H", "discharge", "F_in_max", "leak", "leak_start")


def _plant_table(section: dict, key: str, where: str, source: str) -> dict:
    """``scenario.plant.<key>`` checked: an object naming only tank parameters."""
    table = section.get(key, {}) or {}
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: scenario.plant.{key} must be an object")
    unknown = sorted(set(table) - set(_PLANT_KEYS))
    if unknown:
        raise ConfigError(
            f"{source}: unknown conical_tank parameters {', '.join(unknown)}{where}; "
            f"valid: {', '.join(_PLANT_KEYS)}"
        )
    return table


def _parse_plant(section: dict, source: str) -> TankParams:
    params = _plant_table(section, "params", "", source)
    scale = _plant_table(section, "scale", " in scenario.plant.scale", source)
    values = {}
    for key in _PLANT_KEYS:
        if key in params:
            values[key] = _number(params[key], f"scenario.plant.params.{key}", source)
    # As in the core's scenarios, scale multiplies the parameters (defaults, then overrides,
    # then the factors): it describes the plant the gains were tuned on, so both the law's
    # model and the simulated rig use the scaled values.
    for key, factor_raw in scale.items():
        factor = _number(factor_raw, f"scenario.plant.scale.{key}", source)
        if factor <= 0.0:
            raise ConfigError(
                f"{source}: scenario.plant.scale.{key} must be a positive factor, got {factor:g}"
            )
        values[key] = values.get(key, getattr(TankParams(), key)) * factor
    plant = TankParams(**values)
    for key in ("R", "H", "discharge", "F_in_max"):
        if getattr(plant, key) <= 0.0:
            raise ConfigError(
                f"{source}: scenario.plant.params.{key} must be > 0, got {getattr(plant, key):g}"
            )
    for key in ("leak", "leak_start"):
        if getattr(plant, key) < 0.0:
            raise ConfigError(
                f"{source}: scenario.plant.params.{key} must be >= 0, got {getattr(plant, key):g}"
            )
    return plant


def _parse_settings(section: dict, source: str) -> PiSmcSettings:
    defaults = PiSmcSettings()
    alpha = _number(section.get("alpha", defaults.alpha), "scenario.controller.alpha", source)
    if not 0.0 <= alpha <= 2.0:
        raise ConfigError(f"{source}: scenario.controller.alpha must be in [0, 2], got {alpha:g}")
    switching = section.get("switching", defaults.switching)
    if switching not in SWITCHING_NAMES:
        raise ConfigError(
            f"{source}: unknown switching function {switching!r}; valid: "
            f"{', '.join(SWITCHING_NAMES)}"
        )
    boundary = _number(
        section.get("boundary", defaults.boundary), "scenario.controller.boundary", source
    )
    if boundary <= 0.0:
        raise ConfigError(f"{source}: scenario.controller.boundary must be > 0, got {boundary:g}")
    u_limit = section.get("u_limit")
    if u_limit is not None:
        u_limit = _number(u_limit, "scenario.controller.u_limit", source)
        if u_limit <= 0.0:
            raise ConfigError(
                f"{source}: scenario.controller.u_limit must be > 0 or null, got {u_limit:g}"
            )
    return PiSmcSettings(alpha=alpha, switching=switching, boundary=boundary, u_limit=u_limit)


def _parse_reference(section: dict, source: str) -> Reference:
    if not section:
        return Reference()
    kind = section.get("kind", "constant")
    if kind == "constant":
        return Reference.constant(
            _number(section.get("value", 0.0), "scenario.reference.value", source)
        )
    if kind == "step":
        return Reference(
            kind="step",
            initial=_number(section.get("initial", 0.0), "scenario.reference.initial", source),
            final=_number(section.get("final", 1.0), "scenario.reference.final", source),
            time=_number(section.get("time", 0.0), "scenario.reference.time", source),
        )
    raise ConfigError(
        f"{source}: reference kind {kind!r} is not supported by the tank bridge; "
        f"valid: {', '.join(REFERENCE_KINDS)} (or give --setpoint)"
    )


def _parse_simulation(section: dict, source: str) -> SimulationSettings:
    defaults = SimulationSettings()
    t1 = _number(section.get("t1", defaults.t1), "scenario.simulation.t1", source)
    dt = _number(section.get("dt", defaults.dt), "scenario.simulation.dt", source)
    x0_raw = section.get("x0", [defaults.x0])
    if isinstance(x0_raw, list):
        if len(x0_raw) != 1:
            raise ConfigError(
                f"{source}: scenario.simulation.x0 must hold one value, the initial level"
            )
        x0_raw = x0_raw[0]
    x0 = _number(x0_raw, "scenario.simulation.x0", source)
    raw_sample_time = section.get("sample_time")
    sample_time = (
        dt
        if raw_sample_time is None
        else _number(raw_sample_time, "scenario.simulation.sample_time", source)
    )
    mode = section.get("mode", "continuous")
    if mode not in ("continuous", "sampled"):
        raise ConfigError(
            f"{source}: scenario.simulation.mode {mode!r} is unknown; valid: continuous, sampled"
        )
    if t1 <= 0.0 or dt <= 0.0 or sample_time <= 0.0:
        raise ConfigError(
            f"{source}: scenario.simulation t1, dt and sample_time must be > 0 "
            f"(got {t1:g}, {dt:g}, {sample_time:g})"
        )
    m = round(sample_time / dt)
    if m < 1 or abs(m * dt - sample_time) > 1e-9 * sample_time:
        raise ConfigError(
            f"{source}: scenario.simulation.sample_time {sample_time:g} s must be a whole "
            f"multiple of dt {dt:g} s"
        )
    if x0 < 0.0:
        raise ConfigError(f"{source}: scenario.simulation.x0 must be >= 0 cm, got {x0:g}")
    return SimulationSettings(t1=t1, dt=dt, x0=x0, sample_time=sample_time, mode=mode)
