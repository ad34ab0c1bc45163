"""The documents smcjax reads and writes: scenario TOML and GAINS.json, validated in one place.

JAX-free (NumPy is not needed either): the core, the command line and the NumPy bridge read
documents through this module. Names become registry entries (:mod:`smcjax._spec.registry`) whose
metadata suffices to validate; the classes are imported only when :meth:`Scenario.build`
assembles the closed loop. Every problem is one :class:`ConfigError` line naming the key and,
where there is a fixed set, the valid choices; quoted input is cut (``_registry.quoted``).
``docs/scenario.md`` documents the scenario schema, ``docs/tank-bridge.md`` the gains file.
"""

import dataclasses
import json
import math
import tomllib
from pathlib import Path

from . import registry
from .errors import ConfigError
from .files import read_input
from .parameters import holdable_level
from .registry import cut, quoted

GAINS_SCHEMA = "smcjax.gains/1"
PLANT_NAMES = tuple(registry.PLANTS)
CONTROLLER_NAMES = tuple(registry.CONTROLLERS)
TABLES = ("plant", "controller", "reference", "disturbance", "simulation", "tuning", "robust")
REQUIRED_TABLES = ("plant", "controller", "simulation")
REFERENCE_FIELDS = {
    "constant": {"value": 0.0},
    "step": {"initial": 0.0, "final": 1.0, "time": 0.0},
    "sine": {"amplitude": 1.0, "omega": 1.0, "offset": 0.0},
}
DISTURBANCE_FIELDS = {
    "none": {},
    "constant": {"value": 0.0},
    "sine": {"amplitude": 1.0, "omega": 1.0},
    "pulse": {"area": 1.0, "start": 0.0, "width": 0.01},
    "sum": {"terms": []},
}
MODES = ("continuous", "sampled")
SOLVERS = ("rk4", "euler", "heun", "midpoint", "ralston", "tsit5", "rk4_diffrax", "adaptive")
SWITCHING_NAMES = ("sign", "sat", "tanh")
OBJECTIVES = ("ise", "iae", "itae")
# Optional penalty terms: weight * metric is added to the objective (docs/metrics.md).
WEIGHTED_TERMS = ("reaching_time", "chattering", "chattering_hf_power", "effort", "overshoot")
MAX_STEPS = 10_000_000
# Physical quantities of a scenario (parameters, signal values, times) beyond this magnitude
# overflow the models' squares and products (1e200^2 = inf): no real plant needs them.
MAX_MAGNITUDE = 1e100
MAX_NESTING = 64
ROBUST_KEYS = ("vary", "method", "samples", "seed", "disturbances", "aggregate", "cvar_level")
GRID_METHODS = ("corners", "lhs")
AGGREGATES = ("mean", "worst", "cvar")
MAX_CORNER_PARAMETERS = 12


# --- reading files ------------------------------------------------------------------------
def read_text(path, what: str) -> str:
    """A regular file's text (:func:`~smcjax._spec.files.read_input`), which must be UTF-8."""
    source = quoted(str(path))
    try:
        data = read_input(path, what)
    except FileNotFoundError:
        raise ConfigError(f"cannot read {what} {source}: no such {what}") from None
    except OSError as err:
        raise ConfigError(f"cannot read {what} {source}: {err.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"cannot read {what} {source}: not UTF-8 text (byte 0x{data[err.start]:02x} at "
            f"offset {err.start}); save it as UTF-8"
        ) from None


def _depth(value, limit: int) -> int:
    """Nesting depth of lists and tables, counted without recursion."""
    stack, deepest = [(value, 1)], 0
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict | list):
            deepest = max(deepest, depth)
            if deepest > limit:
                return deepest
            children = node.values() if isinstance(node, dict) else node
            stack.extend((child, depth + 1) for child in children)
    return deepest


def _check_nesting(data, what: str) -> None:
    if _depth(data, MAX_NESTING) > MAX_NESTING:
        raise ConfigError(f"{what} is nested more than {MAX_NESTING} levels deep")


def parse_toml(text: str, source: str) -> dict:
    shown = quoted(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"malformed TOML in {shown}: {str(err)[:200]}") from None
    except RecursionError:
        raise ConfigError(f"malformed TOML in {shown}: nested too deeply") from None
    except ValueError as err:  # an integer of more digits than Python converts
        raise ConfigError(f"malformed TOML in {shown}: {str(err)[:120]}") from None
    _check_nesting(data, f"scenario {shown}")
    return data


def read_json(path, what: str):
    """A JSON document (``NaN`` and ``Infinity`` allowed; the validators refuse them)."""
    source = quoted(str(path))
    text = read_text(path, what)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(
            f"{source}: not a JSON file: not valid JSON at line {err.lineno} column "
            f"{err.colno} ({err.msg}); expected a {what} of schema {GAINS_SCHEMA!r}"
        ) from None
    except RecursionError:
        raise ConfigError(f"{source}: the JSON is nested too deeply") from None
    except ValueError as err:
        raise ConfigError(f"{source}: not a JSON file we can read ({str(err)[:120]})") from None
    _check_nesting(document, f"{what} {source}")
    return document


# --- values -------------------------------------------------------------------------------
def check_keys(table: dict, allowed, where: str, required=()) -> None:
    unknown = sorted(map(str, set(table) - set(allowed)))
    if unknown:
        raise ConfigError(
            f"unknown key{'s' if len(unknown) > 1 else ''} "
            f"{quoted(', '.join(map(repr, unknown)))[1:-1]} in [{where}]; valid: "
            f"{', '.join(allowed)}"
        )
    missing = [key for key in required if key not in table]
    if missing:
        raise ConfigError(f"missing key {', '.join(map(repr, missing))} in [{where}]")


def number(value, where: str, *, limit: float | None = None) -> float:
    """A finite float (bools and strings refused); ``limit`` bounds its magnitude."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number, got {quoted(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise ConfigError(f"{where} must be finite, got {quoted(value)}") from None
    if not math.isfinite(result):
        raise ConfigError(f"{where} must be finite, got {result}")
    if limit is not None and abs(result) > limit:
        raise ConfigError(f"{where} = {result:.4g} is beyond the range |x| <= {limit:g}")
    return result


def physical(value, where: str) -> float:
    return number(value, where, limit=MAX_MAGNITUDE)


def choice(value, valid, what: str) -> str:
    if not isinstance(value, str) or value not in valid:
        raise ConfigError(f"unknown {what} {quoted(value)}; valid: {', '.join(valid)}")
    return value


def _table(data: dict, name: str) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}] must be a table")
    return table


def _names(value, where: str) -> list:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where} must be a list of names, got {quoted(value)}")
    return value


# --- specs ----------------------------------------------------------------------------------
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

    @property
    def motor(self) -> bool:
        return bool(self.options.get("motor", False))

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
    name: str
    gains: dict
    alpha: float = 0.5
    switching: str = "sat"
    boundary: float = 0.05
    u_limit: float | None = None
    blend: float = 0.5
    base: str | None = dataclasses.field(default=None, compare=False)

    @property
    def info(self) -> registry.ControllerInfo:
        return registry.controller_info(self.name, base=self.base)

    def controller(self):
        """The controller object (imports JAX)."""
        info = self.info
        settings = dict(alpha=self.alpha, switching=self.switching, boundary=self.boundary)
        settings |= {key: getattr(self, key) for key in info.settings}
        return info.build(**settings)


@dataclasses.dataclass(frozen=True)
class SignalSpec:
    kind: str
    fields: dict

    def to_dict(self) -> dict:
        if self.kind == "sum":
            return {"kind": "sum", "terms": [term.to_dict() for term in self.fields["terms"]]}
        return {"kind": self.kind, **self.fields}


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

    @property
    def names(self) -> tuple:
        return tuple(self.bounds)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build the simulation with :meth:`build`."""

    plant: PlantSpec
    controller: ControllerSpec
    reference: SignalSpec
    disturbance: SignalSpec
    simulation: SimulationSpec
    tuning: TuningSpec
    robust: dict = dataclasses.field(default_factory=dict)
    source: str | None = None

    def build(self, scale: dict | None = None, *, nominal_model: bool = False):
        """``(system, params, x0, config)`` ready for :func:`smcjax.simulate`.

        ``scale`` multiplies true-plant parameters on top of ``[plant] scale``; with either,
        or with ``nominal_model``, the controller's model keeps the nominal parameters.
        """
        # The factory imports JAX and the models; the schema itself stays JAX-free for the
        # NumPy bridge, so the factory is imported when a loop is built.
        from .._sim.build import build_closed_loop

        return build_closed_loop(self, scale, nominal_model=nominal_model)

    def replace(self, *, gains: dict | None = None, **simulation) -> "Scenario":
        """A copy with other gains and/or simulation settings (``t1``, ``dt``, ``mode`` ...)."""
        data = self.to_dict()
        if gains is not None:
            data["controller"]["gains"] = {**data["controller"]["gains"], **gains}
        data["simulation"].update(simulation)
        return scenario_from_dict(data, source=self.source)

    def to_dict(self) -> dict:
        """The fully resolved scenario (every default filled in), as in GAINS.json."""
        sim = dataclasses.asdict(self.simulation)
        sim["x0"] = list(sim["x0"])
        controller = dataclasses.asdict(self.controller)
        del controller["base"]
        if "blend" not in self.controller.info.settings:
            del controller["blend"]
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
        if self.robust:
            out["robust"] = self.robust
        return out


# --- parsing --------------------------------------------------------------------------------
def parse_signal(table: dict, where: str, kinds: dict, default_kind: str) -> SignalSpec:
    kind = choice(table.get("kind", default_kind), tuple(kinds), f"{where} kind")
    defaults = kinds[kind]
    check_keys(table, ("kind", *defaults), where)
    if kind == "sum":
        terms = table.get("terms", [])
        if not isinstance(terms, list) or not all(isinstance(t, dict) for t in terms):
            raise ConfigError(f"[{where}] terms must be a list of tables")
        nested = {k: v for k, v in kinds.items() if k != "sum"}
        return SignalSpec(
            "sum", {"terms": tuple(parse_signal(t, where, nested, "none") for t in terms)}
        )
    fields = {
        key: physical(table.get(key, value), f"{where}.{key}") for key, value in defaults.items()
    }
    if kind == "sine":
        # The reference's second derivative is amplitude omega^2: keep it finite.
        peak = abs(fields["amplitude"]) * max(1.0, fields["omega"] ** 2)
        if not peak <= MAX_MAGNITUDE:
            raise ConfigError(
                f"{where}: amplitude * omega^2 = {peak:.4g} is beyond |x| <= {MAX_MAGNITUDE:g}"
            )
    if kind == "pulse" and fields["width"] <= 0:
        raise ConfigError(f"{where}.width must be positive, got {fields['width']}")
    return SignalSpec(kind, fields)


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
            raise ConfigError(f"[plant] {key} must be true or false, and only for {name}")
        options[key] = value
    if "motor" in table and "motor" not in info.options:
        raise ConfigError("[plant] motor must be true or false, and only for cart_pole")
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


def check_gains(controller: str, gains: dict) -> None:
    """Gains must be finite; divisors strictly positive, the others non-negative."""
    check_gain_values(registry.controller_info(controller), gains)


def parse_controller(table: dict, plant: PlantSpec, base: str | None = None) -> ControllerSpec:
    if "name" not in table:
        raise ConfigError("missing key 'name' in [controller]")
    info = registry.controller_info(table["name"], base=base)
    name = table["name"]
    allowed = ("name", "gains", "alpha", "switching", "boundary", "u_limit", *info.settings)
    if "blend" in table and "blend" not in info.settings:
        raise ConfigError("[controller] blend is a setting of pi_2smc_pd only")
    check_keys(table, allowed, "controller")
    degree = plant.info.relative_degree
    if degree not in info.relative_degrees:
        hint = "pi_smc" if degree == 1 else "pid_smc"
        raise ConfigError(
            f"controller {quoted(name)} needs a plant of relative degree "
            f"{' or '.join(map(str, info.relative_degrees))}; {quoted(plant.name)[1:-1]} has "
            f"relative degree {degree} (use {hint!r})"
        )
    gains = table.get("gains", {})
    check_gain_names(info, gains, "[controller] ")
    gains = {g: number(gains[g], f"controller.gains.{g}") for g in info.gain_names}
    check_gain_values(info, gains)
    if name == "pid" and degree == 1 and gains["Kd"] != 0:
        raise ConfigError(f"pid on {plant.name} (relative degree 1) needs Kd = 0")
    alpha = number(table.get("alpha", 0.5), "controller.alpha")
    if not 0.0 <= alpha <= 2.0:
        raise ConfigError(f"controller.alpha must be in [0, 2] (3.16), got {alpha}")
    switching = choice(table.get("switching", "sat"), SWITCHING_NAMES, "switching")
    boundary = physical(table.get("boundary", 0.05), "controller.boundary")
    if boundary <= 0:
        raise ConfigError(f"controller.boundary (phi) must be positive, got {boundary}")
    u_limit = table.get("u_limit")
    if u_limit is not None:
        u_limit = number(u_limit, "controller.u_limit")
        if u_limit <= 0:
            raise ConfigError(f"controller.u_limit must be positive, got {u_limit}")
    blend = number(table.get("blend", 0.5), "controller.blend")
    if not 0.0 <= blend <= 1.0:
        raise ConfigError(f"controller.blend must be in [0, 1], got {blend}")
    return ControllerSpec(name, gains, alpha, switching, boundary, u_limit, blend, base)


def check_time_grid(t1, dt, mode="continuous", sample_time=None, solver="rk4") -> None:
    """The rules of a rollout's time grid (shared with :class:`smcjax.SimulationConfig`)."""
    if not (math.isfinite(t1) and t1 > 0):
        raise ConfigError(f"t1 must be a positive number of seconds, got {t1}")
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt must be a positive number of seconds, got {dt}")
    if dt > t1:
        raise ConfigError(f"dt ({dt}) must not exceed t1 ({t1})")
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
    if t1 <= 0:
        raise ConfigError(f"simulation.t1 must be positive, got {t1}")
    if dt <= 0:
        raise ConfigError(f"simulation.dt must be positive, got {dt}")
    if dt > t1:
        raise ConfigError(f"simulation.dt ({dt}) must not exceed t1 ({t1})")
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
    if plant.name == "conical_tank":
        height = plant.parameters().H
        if not 0.0 <= x0[0] <= height:
            raise ConfigError(
                f"simulation.x0: the tank's initial level {x0[0]} cm must be in [0, {height}] cm"
            )
    solver = choice(table.get("solver", "rk4"), SOLVERS, "solver")
    mode = choice(table.get("mode", "continuous"), MODES, "mode")
    sample_time = table.get("sample_time")
    sample_time = None if sample_time is None else physical(sample_time, "simulation.sample_time")
    band = number(table.get("band", 0.02), "simulation.band")
    if not 0.0 < band <= 1.0:
        raise ConfigError(f"simulation.band must be a fraction in (0, 1], got {band}")
    hf_tau = physical(table.get("hf_tau", 0.1), "simulation.hf_tau")
    if not hf_tau >= 1e-12:
        raise ConfigError(
            f"simulation.hf_tau (the chattering filter's time constant) must be at least "
            f"1e-12 s, got {hf_tau}"
        )
    check_time_grid(t1, dt, mode, sample_time, solver)
    return SimulationSpec(t1, dt, x0, solver, mode, sample_time, band, hf_tau)


def parse_tuning(table: dict, controller: ControllerSpec) -> TuningSpec:
    check_keys(table, ("bounds", "objective", "log_scale", "weights"), "tuning")
    bounds = table.get("bounds", {})
    if not isinstance(bounds, dict):
        raise ConfigError("[tuning] bounds must be a table of [lo, hi] pairs")
    info = controller.info
    parsed = {}
    for name, pair in bounds.items():
        if name not in info.gain_names:
            raise ConfigError(
                f"tuning bounds name gain {quoted(name)}, which controller "
                f"{quoted(controller.name)} does not have; valid: "
                f"{', '.join(info.gain_names) or '(none)'}"
            )
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"tuning.bounds.{name} must be [lo, hi]")
        lo, hi = (number(v, f"tuning.bounds.{name}") for v in pair)
        if lo >= hi:
            raise ConfigError(f"tuning.bounds.{name}: lo ({lo}) must be below hi ({hi})")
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
    objective = choice(table.get("objective", "ise"), OBJECTIVES, "objective")
    log_scale = table.get("log_scale", [])
    if isinstance(log_scale, bool):
        log_scale = list(parsed) if log_scale else []
    if not isinstance(log_scale, list):
        raise ConfigError("tuning.log_scale must be true, false or a list of gain names")
    for name in _names(log_scale, "tuning.log_scale"):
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
    return TuningSpec(parsed, objective, tuple(log_scale), weights)


def reference_levels(reference: SignalSpec) -> list[float]:
    """The lowest and highest values a reference takes."""
    f = reference.fields
    if reference.kind == "constant":
        return [f["value"]]
    if reference.kind == "step":
        return [f["initial"], f["final"]]
    return [f["offset"] - abs(f["amplitude"]), f["offset"] + abs(f["amplitude"])]


def check_tank_setpoint(level: float, params, *, leak: bool, what: str = "tank set-point"):
    """A tank set-point must lie in [0, H] and below what the largest inflow can hold, the
    leak's outflow counted when ``leak`` (it opens during the run)."""
    if level < 0:
        raise ConfigError(f"{what} {level} cm is below 0 cm")
    if level > params.H:
        raise ConfigError(f"{what} {level} cm is above the tank's height {params.H} cm")
    reachable = holdable_level(params, leak=leak)
    if level > reachable:
        if leak and params.leak > 0:
            raise ConfigError(
                f"{what} {level} cm cannot be held once the leak opens: the largest inflow "
                f"F_in_max = {params.F_in_max:.4g} cm^3/s against the outflow (discharge + leak) "
                f"sqrt(h) = ({params.discharge:.4g} + {params.leak:.4g}) sqrt(h) holds at most "
                f"{reachable:.4g} cm (F_in_max/(discharge + leak))^2"
            )
        raise ConfigError(
            f"{what} {level} cm cannot be held: the largest inflow "
            f"F_in_max = {params.F_in_max:.4g} cm^3/s holds at most {reachable:.4g} cm "
            f"(F_in_max/discharge)^2"
        )


def _check_feasible_reference(plant: PlantSpec, reference: SignalSpec, t1: float) -> None:
    if plant.name != "conical_tank":
        return
    params = plant.parameters()
    leak = params.leak > 0 and params.leak_start < t1
    for level in reference_levels(reference):
        check_tank_setpoint(level, params, leak=leak)


def _check_pulse_width(spec: SignalSpec, dt: float) -> None:
    if spec.kind == "sum":
        for term in spec.fields["terms"]:
            _check_pulse_width(term, dt)
    elif spec.kind == "pulse" and spec.fields["width"] < dt:
        raise ConfigError(
            f"disturbance pulse width {spec.fields['width']} s is shorter than dt = {dt} s; "
            "a fixed-step solver would miss it"
        )


def _whole_number(value, where: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{where} must be a whole number >= {minimum}, got {quoted(value)}")
    return value


def parse_robust(table: dict, plant: PlantSpec, simulation: SimulationSpec) -> dict:
    """Validate a ``[robust]`` table; return it fully resolved (``{}`` for no table).

    ``plant`` names the valid parameters and gives their nominal values; ``simulation.dt``
    bounds the width of pulse disturbances, as for ``[disturbance]``.
    """
    if not table:
        return {}
    check_keys(table, ROBUST_KEYS, "robust")
    nominal = plant.parameters()
    vary = table.get("vary", {})
    if not isinstance(vary, dict):
        raise ConfigError("[robust] vary must be a table of relative variations, e.g. { m = 0.1 }")
    unknown = sorted(map(str, set(vary) - set(nominal._fields)))
    if unknown:
        raise ConfigError(
            f"unknown {quoted(plant.name)[1:-1]} parameter "
            f"{quoted(', '.join(map(repr, unknown)))[1:-1]} in [robust] vary; "
            f"valid: {', '.join(nominal._fields)}"
        )
    resolved_vary = {}
    for name, value in vary.items():
        fraction = number(value, f"robust.vary.{name}")
        if not 0.0 < fraction < 1.0:
            raise ConfigError(
                f"robust.vary.{name} must be a fraction in (0, 1) (0.1 means +-10 %), got {value}"
            )
        if getattr(nominal, name) == 0.0:
            raise ConfigError(
                f"robust.vary.{name}: the nominal {name} is 0, which a relative variation "
                "leaves at 0"
            )
        resolved_vary[name] = fraction

    method = choice(
        table.get("method", "lhs" if "samples" in table else "corners"),
        GRID_METHODS,
        "robust method",
    )
    out = {"vary": resolved_vary, "method": method}
    if method == "lhs":
        if "samples" not in table:
            raise ConfigError("robust method 'lhs' needs samples = N")
        if not resolved_vary:
            raise ConfigError(
                "robust method 'lhs' needs parameters to vary, e.g. vary = { m = 0.1 }"
            )
        out["samples"] = _whole_number(table["samples"], "robust.samples", 1)
        out["seed"] = _whole_number(table.get("seed", 0), "robust.seed", 0)
    else:
        for key in ("samples", "seed"):
            if key in table:
                raise ConfigError(f"robust.{key} is a setting of method 'lhs' only")
        if len(resolved_vary) > MAX_CORNER_PARAMETERS:
            raise ConfigError(
                f"robust: {len(resolved_vary)} varied parameters make "
                f"{2 ** len(resolved_vary)} corners; use method = 'lhs' with samples = N"
            )

    if "disturbances" in table:
        variants = table["disturbances"]
        if not isinstance(variants, list) or not variants:
            raise ConfigError("[robust] disturbances must be a non-empty list of tables")
        specs = []
        for i, variant in enumerate(variants):
            if not isinstance(variant, dict):
                raise ConfigError(f"robust.disturbances[{i}] must be a table")
            spec = parse_signal(variant, f"robust.disturbances[{i}]", DISTURBANCE_FIELDS, "none")
            _check_pulse_width(spec, simulation.dt)
            specs.append(spec.to_dict())
        out["disturbances"] = specs
    elif not resolved_vary:
        raise ConfigError(
            "[robust] needs parameters to vary (vary = { m = 0.1 }) or a list of disturbances"
        )

    out["aggregate"] = choice(table.get("aggregate", "worst"), AGGREGATES, "robust aggregate")
    if out["aggregate"] == "cvar":
        level = number(table.get("cvar_level", 0.9), "robust.cvar_level")
        if not 0.0 < level < 1.0:
            raise ConfigError(f"robust.cvar_level must be in (0, 1), got {level}")
        out["cvar_level"] = level
    elif "cvar_level" in table:
        raise ConfigError("robust.cvar_level is a setting of aggregate 'cvar' only")
    return out


def scenario_from_dict(data: dict, source: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the TOML's tables, or GAINS.json's scenario).

    A ``"module:attribute"`` plant or controller is looked up beside ``source`` first.
    """
    if not isinstance(data, dict):
        raise ConfigError("a scenario must be a table")
    _check_nesting(data, "the scenario")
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
    plant = parse_plant(_table(data, "plant"), base)
    controller = parse_controller(_table(data, "controller"), plant, base)
    reference = parse_signal(_table(data, "reference"), "reference", REFERENCE_FIELDS, "constant")
    disturbance = parse_signal(
        _table(data, "disturbance"), "disturbance", DISTURBANCE_FIELDS, "none"
    )
    simulation = parse_simulation(_table(data, "simulation"), plant)
    _check_pulse_width(disturbance, simulation.dt)
    _check_feasible_reference(plant, reference, simulation.t1)
    tuning = parse_tuning(_table(data, "tuning"), controller)
    robust = parse_robust(_table(data, "robust"), plant, simulation)
    return Scenario(plant, controller, reference, disturbance, simulation, tuning, robust, source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    text = read_text(path, "scenario")
    return scenario_from_dict(parse_toml(text, str(path)), source=str(path))


# --- GAINS.json -------------------------------------------------------------------------------
def gains_document(scenario: Scenario, gains: dict, **fields) -> dict:
    """The GAINS.json document (schema ``smcjax.gains/1``) of ``gains`` tuned on ``scenario``:
    the schema, then ``scenario`` (resolved, with these gains), ``controller``, ``gains`` and
    the run's other ``fields`` in the order given."""
    head = {"schema": GAINS_SCHEMA}
    if "smcjax_version" in fields:
        head["smcjax_version"] = fields.pop("smcjax_version")
    if scenario.source is not None:
        # Where a "module:attribute" plant or controller of the scenario was found: refine
        # looks there when the module is not beside the gains file (scenario_from_gains_document).
        head["scenario_file"] = str(Path(scenario.source).resolve())
    return {
        **head,
        "scenario": scenario.replace(gains=gains).to_dict(),
        "controller": scenario.controller.name,
        "gains": dict(gains),
        **fields,
    }


def _user_module_base(data: dict, recorded: str | None) -> str | None:
    """``recorded`` (a scenario file's path) if its folder holds the module of every
    ``"module:attribute"`` name of the scenario's plant and controller, else None."""
    if recorded is None:
        return None
    names = [
        table.get("name")
        for table in (data.get("plant"), data.get("controller"))
        if isinstance(table, dict)
    ]
    specs = [n for n in names if isinstance(n, str) and ":" in n]
    folder = Path(recorded).parent
    found = specs and all(registry.module_beside(spec, folder) is not None for spec in specs)
    return recorded if found else None


def check_gains_envelope(document, source: str) -> dict:
    """A gains document: a JSON object of schema ``smcjax.gains/1``."""
    if not isinstance(document, dict):
        raise ConfigError(
            f"{source}: has schema None (a JSON {type(document).__name__}, not an object); "
            f"expected {GAINS_SCHEMA!r}"
        )
    schema = document.get("schema")
    if schema != GAINS_SCHEMA:
        shown = "missing" if schema is None else quoted(schema)
        raise ConfigError(f"{source}: has schema {shown}; expected {GAINS_SCHEMA!r}")
    return document


def read_gains_document(path) -> dict:
    """Read a GAINS.json (or REFINED.json): UTF-8 JSON of schema ``smcjax.gains/1``."""
    return check_gains_envelope(read_json(path, "gains file"), cut(str(path)))


def document_gains(document: dict, info: registry.ControllerInfo, source: str) -> dict:
    """The document's ``gains``, validated against the controller it is applied to.

    One rule for every reader (``simulate --gains``, ``refine``, ``tank run``): a gains file
    names each gain of its controller, finite, positive gains > 0 and the others >= 0.
    """
    controller = document.get("controller", info.name)
    if controller != info.name:
        raise ConfigError(
            f"{source}: the gains file is for controller {quoted(controller)}, the scenario "
            f"uses {quoted(info.name)}"
        )
    gains = document.get("gains")
    check_gain_names(info, gains, f"{source}: ")
    return check_gain_values(info, gains, f"{source}: ")


def scenario_from_gains_document(document: dict, source: str) -> tuple[Scenario, dict]:
    """``(scenario with the document's gains, gains)`` of a gains document with a scenario.

    ``source`` names the document in messages. A ``"module:attribute"`` plant or controller
    is looked up beside the scenario file the gains were tuned from (``scenario_file``, when
    that folder still holds the module), else beside the gains file when ``source`` is its
    path, then on ``sys.path``.
    """
    shown = cut(str(source))
    data = document.get("scenario")
    if not isinstance(data, dict):
        raise ConfigError(
            f"{shown}: the gains document has no 'scenario'; refine needs the tuned scenario"
        )
    recorded = document.get("scenario_file")
    if recorded is not None and not isinstance(recorded, str):
        raise ConfigError(
            f"{shown}: 'scenario_file' must be a path (a string), got {quoted(recorded)}"
        )
    here = source if Path(source).is_file() else None
    scenario_base = _user_module_base(data, recorded)
    scenario = scenario_from_dict(data, source=scenario_base or here)
    gains = document_gains(document, scenario.controller.info, shown)
    return scenario.replace(gains=gains), gains
