"""The scenario document: ``[plant]``, ``[controller]``, ``[simulation]``, ``[tuning]`` (and
``[reference]``, ``[disturbance]``, ``[robust]`` from their own modules), validated into a
:class:`Scenario`, pure data.

Names become registry entries (:mod:`smcjax._spec.registry`) whose metadata suffices to
validate: each plant's and law's own checks are in its entry, so this parser names no plant and
no law. ``docs/scenario.md`` documents the schema; :func:`smcjax.build_closed_loop` turns a
scenario into the closed loop.
"""

import dataclasses
import itertools
import math
from pathlib import Path

from .. import registry
from ..errors import ConfigError
from ..text import cut, quoted
from .actuator import ActuatorSpec, parse_actuator
from .constraints import parse_constraints
from .objectives import parse_objectives
from .read import check_nesting, parse_toml, read_text
from .robust import parse_robust
from .sensor import EstimatorSpec, SensorSpec, parse_estimator, parse_sensor
from .signals import (
    DISTURBANCE_FIELDS,
    REFERENCE_FIELDS,
    SignalSpec,
    check_pulse_width,
    parse_signal,
    reference_levels,
)
from .values import MAX_MAGNITUDE, check_keys, choice, names, number, physical, table_of

TABLES = (
    "plant",
    "controller",
    "reference",
    "disturbance",
    "simulation",
    "tuning",
    "robust",
    "actuator",
    "sensor",
    "estimator",
)
REQUIRED_TABLES = ("plant", "controller", "simulation")
MODES = ("continuous", "sampled")
# The fixed-step solvers written out in smcjax._sim.solvers, those stepped through diffrax, and
# diffrax's adaptive Tsit5 (the reference runs): smcjax._sim.solvers implements these names.
FUSED_SOLVERS = ("rk4", "heun", "midpoint", "ralston", "tsit5")
DIFFRAX_STEP_SOLVERS = ("euler", "rk4_diffrax")
SOLVERS = ("rk4", "euler", "heun", "midpoint", "ralston", "tsit5", "rk4_diffrax", "adaptive")
SWITCHING_NAMES = ("sign", "sat", "tanh")
OBJECTIVES = ("ise", "iae", "itae")
# Optional penalty terms: weight * metric is added to the objective (docs/metrics.md).
WEIGHTED_TERMS = ("reaching_time", "chattering", "chattering_hf_power", "effort", "overshoot")
MAX_STEPS = 10_000_000


@dataclasses.dataclass(frozen=True)
class PlantSpec:
    """``[plant]``: the plant's registry entry, its parameter overrides and scale factors."""

    name: str
    params: dict
    scale: dict
    options: dict = dataclasses.field(default_factory=dict)
    base: str | None = None

    @property
    def info(self) -> registry.PlantInfo:
        return registry.plant_info(self.name, base=self.base)

    def plant(self):
        """The plant object (imports JAX)."""
        return self.info.build(**self.options)

    def nominal(self):
        """The parameters the controller's model is built from: defaults, then overrides."""
        return self.info.default_params()._replace(**self.params)

    def parameters(self, scale: dict | None = None):
        """The true plant's parameters: defaults, overrides, then the scale factors."""
        params = self.nominal()
        factors = {**self.scale, **(scale or {})}
        return params._replace(**{k: getattr(params, k) * v for k, v in factors.items()})


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """``[controller]``: the law's registry entry, its gains and settings.

    ``settings`` holds the law's own settings (its entry's ``settings``: pi_2smc_pd's
    ``blend``), every one resolved to its value.
    """

    name: str
    gains: dict
    alpha: float = 0.5
    switching: str = "sat"
    boundary: float = 0.05
    u_limit: float | None = None
    settings: dict = dataclasses.field(default_factory=dict)
    base: str | None = dataclasses.field(default=None, compare=False)

    @property
    def info(self) -> registry.ControllerInfo:
        return registry.controller_info(self.name, base=self.base)

    @property
    def needs_sample_time(self) -> bool:
        """Whether the law reads the sample time: an implicit switching term or a
        discrete-time law (:func:`check_sampling`)."""
        implicit = self.settings.get("discretisation") == "implicit"
        return implicit or self.info.sampled_gain_intervals is not None

    def controller(self, sample_time: float | None = None):
        """The controller object (imports JAX); ``sample_time``, the loop's, is passed to a
        law that reads it (:attr:`needs_sample_time`)."""
        settings = dict(alpha=self.alpha, switching=self.switching, boundary=self.boundary)
        if self.needs_sample_time:
            settings["sample_time"] = sample_time
        return self.info.build(**settings, **self.settings)


@dataclasses.dataclass(frozen=True)
class SimulationSpec:
    t1: float
    dt: float
    x0: tuple
    solver: str = "rk4"
    mode: str = "continuous"
    sample_time: float | None = None
    band: float = 0.02
    hf_tau: float = 0.1


@dataclasses.dataclass(frozen=True)
class TuningSpec:
    bounds: dict
    objective: str = "ise"
    log_scale: tuple = ()
    weights: dict = dataclasses.field(default_factory=dict)
    # Upper bounds on metrics (smcjax._spec.schema.constraints), in CONSTRAINT_METRICS order.
    constraints: dict = dataclasses.field(default_factory=dict)
    # Two or three metrics a multi-objective tune minimises (smcjax._spec.schema.objectives);
    # empty: one objective.
    objectives: tuple = ()

    @property
    def names(self) -> tuple:
        return tuple(self.bounds)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario: pure data. :func:`smcjax.build_closed_loop` builds its loop."""

    plant: PlantSpec
    controller: ControllerSpec
    reference: SignalSpec
    disturbance: SignalSpec
    simulation: SimulationSpec
    tuning: TuningSpec
    robust: dict = dataclasses.field(default_factory=dict)
    source: str | None = None
    actuator: ActuatorSpec | None = None
    sensor: SensorSpec | None = None
    estimator: EstimatorSpec | None = None

    def replace(self, *, gains: dict | None = None, **simulation) -> "Scenario":
        """A copy with other gains and/or simulation settings (``t1``, ``dt``, ``mode`` ...)."""
        data = self.to_dict()
        if gains is not None:
            # Tuned estimator parameters (estimator.<name>) go to the [estimator] table.
            own = {k: v for k, v in gains.items() if not k.startswith(ESTIMATOR_PREFIX)}
            data["controller"]["gains"] = {**data["controller"]["gains"], **own}
            for key, value in gains.items():
                if key.startswith(ESTIMATOR_PREFIX) and "estimator" in data:
                    data["estimator"][key[len(ESTIMATOR_PREFIX) :]] = value
        data["simulation"].update(simulation)
        return scenario_from_dict(data, source=self.source)

    def to_dict(self) -> dict:
        """The fully resolved scenario (every default filled in), as in GAINS.json."""
        sim = dataclasses.asdict(self.simulation)
        sim["x0"] = list(sim["x0"])
        controller = dataclasses.asdict(self.controller)
        del controller["base"]
        # A choice at its default is not written (registry.Setting): the documents of today's
        # laws read as before the choice existed.
        own = self.controller.info.settings
        controller.update(
            {
                key: value
                for key, value in controller.pop("settings").items()
                if not (key in own and own[key].choices and value == own[key].default)
            }
        )
        out = {
            "plant": {
                "name": self.plant.name,
                "params": self.plant.nominal()._asdict(),
                "scale": dict(self.plant.scale),
                **self.plant.options,
            },
            "controller": controller,
            "reference": self.reference.to_dict(),
            "disturbance": self.disturbance.to_dict(),
            "simulation": sim,
        }
        if self.tuning.bounds:
            out["tuning"] = {
                "bounds": {k: list(v) for k, v in self.tuning.bounds.items()},
                "objective": self.tuning.objective,
                "log_scale": list(self.tuning.log_scale),
                "weights": dict(self.tuning.weights),
            }
            # Written only when there are some: the documents of unconstrained scenarios
            # read as before constraints existed.
            if self.tuning.constraints:
                out["tuning"]["constraints"] = dict(self.tuning.constraints)
            if self.tuning.objectives:  # likewise
                out["tuning"]["objectives"] = list(self.tuning.objectives)
        if self.robust:
            out["robust"] = self.robust
        if self.actuator is not None:
            out["actuator"] = self.actuator.to_dict()
        if self.sensor is not None:
            out["sensor"] = self.sensor.to_dict()
        if self.estimator is not None:
            out["estimator"] = self.estimator.to_dict()
        return out


def _check_rules(info: registry.PlantInfo, params, where: str) -> None:
    for key, rule in info.rules.items():
        value = getattr(params, key)
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            raise ConfigError(f"{where} {key} = {value:.4g} is beyond |x| <= {MAX_MAGNITUDE:g}")
        bad = {
            "positive": value <= 0 or value < 1e-100,
            "non-negative": value < 0,
            "nonzero": abs(value) < 1e-100,
        }[rule]
        if bad:
            floor = " (at least 1e-100)" if rule == "positive" else ""
            raise ConfigError(
                f"{info.name} parameter {key} must be {rule}{floor}, got {value:.6g}"
            )
    for key, value in params._asdict().items():
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            raise ConfigError(f"{where} {key} = {value:.4g} is beyond |x| <= {MAX_MAGNITUDE:g}")


def parse_plant(table: dict, base: str | None = None) -> PlantSpec:
    if "name" not in table:
        raise ConfigError("missing key 'name' in [plant]")
    info = registry.plant_info(table["name"], base=base)
    name = table["name"]
    _check_owned_keys(table, info.options, "plant", _owners(registry.PLANTS, "options"))
    check_keys(table, ("name", "params", "scale", *info.options), "plant")
    defaults = info.params._fields
    specs = {}
    for key in ("params", "scale"):
        values = table.get(key, {})
        if not isinstance(values, dict):
            raise ConfigError(f"[plant] {key} must be a table")
        unknown = sorted(map(str, set(values) - set(defaults)))
        if unknown:
            raise ConfigError(
                f"unknown {quoted(name)[1:-1]} parameter "
                f"{quoted(', '.join(map(repr, unknown)))[1:-1]} in [plant] {key}; "
                f"valid: {', '.join(defaults)}"
            )
        specs[key] = {k: physical(v, f"plant.{key}.{k}") for k, v in values.items()}
    for k, v in specs["scale"].items():
        if v <= 0:
            raise ConfigError(f"plant.scale.{k} must be a positive factor, got {v}")
    options = {}
    for key, default in info.options.items():
        value = table.get(key, default)
        if not isinstance(value, type(default)):
            raise ConfigError(
                f"[plant] {key} must be {type(default).__name__} ({default!r} by default)"
            )
        options[key] = value
    spec = PlantSpec(name, specs["params"], specs["scale"], options, base)
    _check_rules(info, spec.nominal(), "plant.params")
    _check_rules(info, spec.parameters(), "the scaled plant's")
    return spec


def check_gain_values(info: registry.ControllerInfo, gains: dict, where: str = "") -> dict:
    """Every gain a finite number; the positive ones > 0, the others >= 0. Returns floats."""
    out = {}
    for name, value in gains.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}gain {name} must be a number, got {quoted(value)}")
        try:
            number_ = float(value)
        except OverflowError:
            number_ = math.inf
        if not math.isfinite(number_):
            raise ConfigError(
                f"{where}gain {name} is {number_}, not finite; every gain of "
                f"{', '.join(info.gain_names)} must be a finite number"
            )
        if name in info.positive_gains and number_ <= 0:
            raise ConfigError(f"{where}gain {name} must be > 0 for {info.name}, got {number_:g}")
        if number_ < 0:
            raise ConfigError(f"{where}gain {name} must be >= 0 for {info.name}, got {number_:g}")
        lo, hi = info.gain_intervals.get(name, (-math.inf, math.inf))
        if not lo < number_ < hi:
            raise ConfigError(
                f"{where}gain {name} of {info.name} must be in ({lo:g}, {hi:g}), got {number_:g}"
            )
        out[name] = number_
    return out


def check_gain_names(info: registry.ControllerInfo, gains, where: str = "") -> None:
    """``gains`` names each gain of the controller, and no other (one rule for a scenario's
    ``[controller] gains`` and every gains file)."""
    expected = ", ".join(info.gain_names) or "(none)"
    if gains is None or (info.gain_names and gains == {}):
        raise ConfigError(f"{where}missing gains; expected an object with {expected}")
    if not isinstance(gains, dict):
        raise ConfigError(
            f"{where}gains must be a table (an object) of {expected}, got {cut(repr(gains))}"
        )
    unknown = sorted(map(str, set(gains) - set(info.gain_names)))
    if unknown:
        raise ConfigError(
            f"{where}unknown gains {quoted(', '.join(unknown))[1:-1]} for "
            f"{quoted(info.name)[1:-1]}; valid: {expected}"
        )
    missing = [g for g in info.gain_names if g not in gains]
    if missing:
        raise ConfigError(f"{where}missing gains {', '.join(missing)}; expected {expected}")


def parse_controller(table: dict, plant: PlantSpec, base: str | None = None) -> ControllerSpec:
    if "name" not in table:
        raise ConfigError("missing key 'name' in [controller]")
    info = registry.controller_info(table["name"], base=base)
    name = table["name"]
    allowed = ("name", "gains", "alpha", "switching", "boundary", "u_limit", *info.settings)
    _check_owned_keys(
        table, info.settings, "controller", _owners(registry.CONTROLLERS, "settings")
    )
    check_keys(table, allowed, "controller")
    channels = len(plant.info.outputs)
    if channels != 1:
        raise ConfigError(
            f"controller {quoted(name)} is single-output; {quoted(plant.name)[1:-1]} has "
            f"{channels} outputs ({', '.join(plant.info.outputs)})"
        )
    if info.needs_subsystems and plant.info.subsystems is None:
        raise ConfigError(
            f"controller {quoted(name)} needs a plant that declares two subsystems (a "
            f"position and rate each, e.g. overhead_crane's cart and swing); "
            f"{quoted(plant.name)[1:-1]} declares none"
        )
    degree = plant.info.relative_degree
    if degree not in info.relative_degrees:
        hint = {1: "pi_smc", 2: "pid_smc"}.get(degree, "hosm")
        raise ConfigError(
            f"controller {quoted(name)} needs a plant of relative degree "
            f"{' or '.join(map(str, info.relative_degrees))}; {quoted(plant.name)[1:-1]} has "
            f"relative degree {degree} (use {hint!r})"
        )
    gains = table.get("gains", {})
    check_gain_names(info, gains, "[controller] ")
    gains = {g: number(gains[g], f"controller.gains.{g}") for g in info.gain_names}
    check_gain_values(info, gains)
    if info.check_gains is not None:
        info.check_gains(gains, degree)
    alpha = number(table.get("alpha", ControllerSpec.alpha), "controller.alpha")
    if not 0.0 <= alpha <= 2.0:
        raise ConfigError(f"controller.alpha must be in [0, 2] (3.16), got {alpha}")
    switching = choice(table.get("switching", info.switching), SWITCHING_NAMES, "switching")
    boundary = physical(table.get("boundary", ControllerSpec.boundary), "controller.boundary")
    if boundary <= 0:
        raise ConfigError(f"controller.boundary (phi) must be positive, got {boundary}")
    u_limit = table.get("u_limit")
    if u_limit is not None:
        u_limit = number(u_limit, "controller.u_limit")
        if u_limit <= 0:
            raise ConfigError(f"controller.u_limit must be positive, got {u_limit}")
    settings = {}
    for key, setting in info.settings.items():
        if setting.choices:
            settings[key] = choice(table.get(key, setting.default), setting.choices, key)
            continue
        value = number(table.get(key, setting.default), f"controller.{key}")
        if not setting.lo <= value <= setting.hi:
            raise ConfigError(
                f"controller.{key} must be in [{setting.lo:g}, {setting.hi:g}], got {value}"
            )
        settings[key] = value
    if settings.get("discretisation") == "implicit" and switching != "sign":
        raise ConfigError(
            f"controller.discretisation 'implicit' is the implicit Euler step of the sign "
            f"function; it needs switching 'sign', got {quoted(switching)}"
        )
    return ControllerSpec(name, gains, alpha, switching, boundary, u_limit, settings, base)


def check_sampling(
    controller: ControllerSpec, simulation: "SimulationSpec", tuning: "TuningSpec"
) -> None:
    """The rules that tie a law to the sample time: an implicit switching term and a
    discrete-time law (its entry's ``sampled_gain_intervals``) need mode ``sampled``, and the
    discrete-time law's gains, and its tuning box, lie in its intervals at that sample time
    (docs/derivations.md, "Discrete-time SMC" and "Implicit discretisation")."""
    info = controller.info
    implicit = controller.settings.get("discretisation") == "implicit"
    sampled_intervals = info.sampled_gain_intervals
    discrete = sampled_intervals is not None
    if (implicit or discrete) and simulation.mode != "sampled":
        what = (
            "controller.discretisation 'implicit' discretises the switching term at the "
            "sample time"
            if implicit
            else f"controller {quoted(controller.name)} is a discrete-time law"
        )
        raise ConfigError(f"{what}; it needs simulation.mode 'sampled' with a sample_time")
    if sampled_intervals is None:
        return
    intervals = sampled_intervals(simulation.sample_time)
    where = f" at sample_time {simulation.sample_time:g} s"
    for name, (lo, hi) in intervals.items():
        value = controller.gains[name]
        if not lo < value < hi:
            raise ConfigError(
                f"gain {name} of {info.name} must be in ({lo:g}, {hi:g}){where}, got {value:g}"
            )
        if name in tuning.bounds:
            box_lo, box_hi = tuning.bounds[name]
            if not lo < box_lo < box_hi < hi:
                raise ConfigError(
                    f"tuning.bounds.{name}: gain {name} of {info.name} must be in "
                    f"({lo:g}, {hi:g}){where}; the bounds [{box_lo:g}, {box_hi:g}] leave it"
                )


def _owners(table: dict, attribute: str) -> dict:
    """Each optional key of the built-in entries (plant options, law settings) -> the names of
    the entries that have it."""
    owners: dict[str, list] = {}
    for name, info in table.items():
        for key in getattr(info, attribute):
            owners.setdefault(key, []).append(name)
    return owners


def _check_owned_keys(table: dict, own, where: str, owners: dict) -> None:
    """A key that another entry owns (``motor`` on a plant other than cart_pole) is named so."""
    for key in table:
        if key in owners and key not in own:
            raise ConfigError(f"[{where}] {key} is a setting of {', '.join(owners[key])} only")


def check_time_grid(
    t1, dt, mode="continuous", sample_time=None, solver="rk4", *, where: str = ""
) -> None:
    """The rules of a rollout's time grid, one definition for ``[simulation]`` and
    :class:`smcjax.SimulationConfig`; ``where`` prefixes the key names in messages."""
    if not (math.isfinite(t1) and t1 > 0):
        raise ConfigError(f"{where}t1 must be a positive number of seconds, got {t1}")
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"{where}dt must be a positive number of seconds, got {dt}")
    if dt > t1:
        raise ConfigError(f"{where}dt ({dt}) must not exceed t1 ({t1})")
    if t1 / dt > MAX_STEPS:
        raise ConfigError(
            f"t1/dt = {t1 / dt:.4g} steps is more than {MAX_STEPS:,}; raise dt or shorten t1"
        )
    steps = round(t1 / dt)
    if abs(steps * dt - t1) > 1e-9 * t1:
        raise ConfigError(f"t1 ({t1}) must be a whole multiple of dt ({dt})")
    choice(solver, SOLVERS, "solver")
    choice(mode, MODES, "mode")
    if mode == "sampled":
        if sample_time is None or not sample_time > 0:
            raise ConfigError("mode 'sampled' needs a positive sample_time")
        ratio = sample_time / dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ConfigError(f"sample_time ({sample_time}) must be a whole multiple of dt ({dt})")
        if steps % round(ratio):
            raise ConfigError(f"t1 ({t1}) must be a whole multiple of sample_time ({sample_time})")
        if solver == "adaptive":
            raise ConfigError("solver 'adaptive' runs in mode 'continuous' only")


def parse_simulation(table: dict, plant: PlantSpec) -> SimulationSpec:
    allowed = ("t1", "dt", "x0", "solver", "mode", "sample_time", "band", "hf_tau")
    check_keys(table, allowed, "simulation", required=("t1", "dt"))
    t1 = physical(table["t1"], "simulation.t1")
    dt = physical(table["dt"], "simulation.dt")
    solver = choice(table.get("solver", SimulationSpec.solver), SOLVERS, "solver")
    mode = choice(table.get("mode", SimulationSpec.mode), MODES, "mode")
    sample_time = table.get("sample_time")
    sample_time = None if sample_time is None else physical(sample_time, "simulation.sample_time")
    check_time_grid(t1, dt, mode, sample_time, solver, where="simulation.")
    info = plant.info
    x0 = table.get("x0", list(info.x0))
    if not isinstance(x0, list):
        raise ConfigError("simulation.x0 must be a list of numbers")
    if len(x0) != len(info.states):
        raise ConfigError(
            f"simulation.x0 has {len(x0)} values; {quoted(plant.name)[1:-1]} has "
            f"{len(info.states)} states ({', '.join(info.states)})"
        )
    x0 = tuple(physical(v, "simulation.x0") for v in x0)
    if info.check_state is not None:
        info.check_state(plant.parameters(), x0)
    band = number(table.get("band", SimulationSpec.band), "simulation.band")
    if not 0.0 < band <= 1.0:
        raise ConfigError(f"simulation.band must be a fraction in (0, 1], got {band}")
    hf_tau = physical(table.get("hf_tau", SimulationSpec.hf_tau), "simulation.hf_tau")
    if not hf_tau >= 1e-12:
        raise ConfigError(
            f"simulation.hf_tau (the chattering filter's time constant) must be at least "
            f"1e-12 s, got {hf_tau}"
        )
    return SimulationSpec(t1, dt, x0, solver, mode, sample_time, band, hf_tau)


ESTIMATOR_PREFIX = "estimator."


def _estimator_bounds(name: str, lo: float, hi: float, estimator) -> None:
    """An ``estimator.<parameter>`` bound: the scenario's estimator has that parameter and
    the box stays inside its interval."""
    parameter = name[len(ESTIMATOR_PREFIX) :]
    if estimator is None or parameter not in estimator.parameters:
        valid = [] if estimator is None else [f"estimator.{k}" for k in estimator.parameters]
        raise ConfigError(
            f"tuning bounds name {quoted(name)}, which the scenario's estimator does not have; "
            f"valid: {', '.join(valid) or '(none: the scenario has no [estimator])'}"
        )
    setting = estimator.info.parameters[parameter]
    if not setting.lo <= lo < hi <= setting.hi:
        raise ConfigError(
            f"tuning.bounds.{name}: {parameter} of {estimator.kind} must be in "
            f"[{setting.lo:g}, {setting.hi:g}]; the bounds [{lo:g}, {hi:g}] leave it"
        )


def _check_gain_box(info: registry.ControllerInfo, controller, bounds: dict, degree) -> None:
    """The law's own gain rule (``check_gains``: twisting's r1 > r2) at every corner of the
    tuning box, the untuned gains at the scenario's values: a rule linear in the gains (all
    of the built-in ones) then holds in the whole box, so no tuned gain breaks it."""
    tuned = [name for name in bounds if name in info.gain_names]
    if info.check_gains is None or not tuned:
        return
    for corner in itertools.product(*(bounds[name] for name in tuned)):
        gains = {**controller.gains, **dict(zip(tuned, corner, strict=True))}
        try:
            info.check_gains(gains, degree)
        except ConfigError as err:
            raise ConfigError(
                f"tuning.bounds leave the gain rule of {info.name} at a corner of the box: {err}"
            ) from None


def parse_tuning(
    table: dict, controller: ControllerSpec, estimator=None, degree: int | None = None
) -> TuningSpec:
    check_keys(
        table,
        ("bounds", "objective", "log_scale", "weights", "constraints", "objectives"),
        "tuning",
    )
    bounds = table.get("bounds", {})
    if not isinstance(bounds, dict):
        raise ConfigError("[tuning] bounds must be a table of [lo, hi] pairs")
    info = controller.info
    parsed = {}
    for name, pair in bounds.items():
        tunes_estimator = isinstance(name, str) and name.startswith(ESTIMATOR_PREFIX)
        if name not in info.gain_names and not tunes_estimator:
            raise ConfigError(
                f"tuning bounds name gain {quoted(name)}, which controller "
                f"{quoted(controller.name)} does not have; valid: "
                f"{', '.join(info.gain_names) or '(none)'} (and estimator.<parameter>)"
            )
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"tuning.bounds.{name} must be [lo, hi]")
        lo, hi = (number(v, f"tuning.bounds.{name}") for v in pair)
        if lo >= hi:
            raise ConfigError(f"tuning.bounds.{name}: lo ({lo}) must be below hi ({hi})")
        if tunes_estimator:
            _estimator_bounds(name, lo, hi, estimator)
            parsed[name] = (lo, hi)
            continue
        if name in info.positive_gains and lo <= 0:
            raise ConfigError(f"tuning.bounds.{name}: gain {name} must stay positive, lo = {lo}")
        if lo < 0:
            raise ConfigError(f"tuning.bounds.{name}: gains are non-negative, lo = {lo}")
        inside_lo, inside_hi = info.gain_intervals.get(name, (-math.inf, math.inf))
        if not inside_lo < lo < hi < inside_hi:
            raise ConfigError(
                f"tuning.bounds.{name}: gain {name} of {info.name} must be in "
                f"({inside_lo:g}, {inside_hi:g}); the bounds [{lo:g}, {hi:g}] leave it"
            )
        parsed[name] = (lo, hi)
    _check_gain_box(info, controller, parsed, degree)
    objective = choice(table.get("objective", "ise"), OBJECTIVES, "objective")
    log_scale = table.get("log_scale", [])
    if isinstance(log_scale, bool):
        log_scale = list(parsed) if log_scale else []
    if not isinstance(log_scale, list):
        raise ConfigError("tuning.log_scale must be true, false or a list of gain names")
    for name in names(log_scale, "tuning.log_scale"):
        if name not in parsed:
            raise ConfigError(
                f"tuning.log_scale names {quoted(name)}, which has no bounds; valid: "
                f"{', '.join(parsed)}"
            )
        if parsed[name][0] <= 0:
            raise ConfigError(f"tuning.log_scale: {name} needs lo > 0 for a log scale")
    weights = table.get("weights", {})
    if not isinstance(weights, dict):
        raise ConfigError("[tuning] weights must be a table")
    unknown = sorted(map(str, set(weights) - set(WEIGHTED_TERMS)))
    if unknown:
        raise ConfigError(
            f"unknown tuning weight {quoted(', '.join(map(repr, unknown)))[1:-1]}; valid: "
            f"{', '.join(WEIGHTED_TERMS)}"
        )
    weights = {k: number(v, f"tuning.weights.{k}") for k, v in weights.items()}
    for k, v in weights.items():
        if v < 0:
            raise ConfigError(
                f"tuning.weights.{k} must be >= 0 (a negative weight rewards {k}), got {v}"
            )
    constraints = parse_constraints(table.get("constraints", {}))
    objectives = parse_objectives(table["objectives"]) if "objectives" in table else ()
    return TuningSpec(parsed, objective, tuple(log_scale), weights, constraints, objectives)


def scenario_from_dict(data: dict, source: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the TOML's tables, or GAINS.json's scenario).

    A ``"module:attribute"`` plant or controller is looked up beside ``source`` first.
    """
    if not isinstance(data, dict):
        raise ConfigError("a scenario must be a table")
    check_nesting(data, "the scenario")
    unknown = sorted(map(str, set(data) - set(TABLES)))
    if unknown:
        raise ConfigError(
            f"unknown table {quoted(', '.join(f'[{u}]' for u in unknown))[1:-1]}; valid: "
            f"{', '.join(f'[{t}]' for t in TABLES)}"
        )
    missing = [t for t in REQUIRED_TABLES if t not in data]
    if missing:
        raise ConfigError(f"missing table {', '.join(f'[{m}]' for m in missing)}")
    base = str(Path(source).resolve().parent) if source is not None else None
    plant = parse_plant(table_of(data, "plant"), base)
    controller = parse_controller(table_of(data, "controller"), plant, base)
    reference = parse_signal(
        table_of(data, "reference"), "reference", REFERENCE_FIELDS, "constant"
    )
    disturbance = parse_signal(
        table_of(data, "disturbance"), "disturbance", DISTURBANCE_FIELDS, "none"
    )
    simulation = parse_simulation(table_of(data, "simulation"), plant)
    check_pulse_width(disturbance, simulation.dt)
    if plant.info.check_reference is not None:
        levels = reference_levels(reference)
        plant.info.check_reference(plant.parameters(), levels, simulation.t1)
    actuator = parse_actuator(table_of(data, "actuator"), simulation.dt, simulation.solver)
    steps = round(simulation.t1 / simulation.dt)
    if simulation.mode == "sampled":
        steps //= round(simulation.sample_time / simulation.dt)
    sensor = parse_sensor(table_of(data, "sensor"), plant.info.states, steps, simulation.solver)
    estimator = parse_estimator(table_of(data, "estimator"), plant.info, sensor, base)
    tuning = parse_tuning(
        table_of(data, "tuning"), controller, estimator, plant.info.relative_degree
    )
    check_sampling(controller, simulation, tuning)
    robust = parse_robust(table_of(data, "robust"), plant, simulation)
    return Scenario(
        plant,
        controller,
        reference,
        disturbance,
        simulation,
        tuning,
        robust,
        source,
        actuator,
        sensor,
        estimator,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    text = read_text(path, "scenario")
    return scenario_from_dict(parse_toml(text, str(path)), source=str(path))
