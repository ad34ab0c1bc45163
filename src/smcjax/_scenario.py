"""Scenario files: the TOML schema, its validation, and building the closed loop from it.

Every problem is reported as a one-line :class:`ConfigError` naming the key and, where there
is a fixed set, the valid choices. ``docs/scenario.md`` documents the schema.
"""

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from ._errors import ConfigError

PLANT_NAMES = ("inverted_pendulum", "cart_pole", "van_der_pol", "conical_tank")
CONTROLLER_NAMES = (
    "none",
    "pid",
    "smc",
    "pid_smc_eq",
    "pid_smc",
    "pi_smc",
    "pi_2smc",
    "pi_2smc_pd",
    "super_twisting",
    "terminal",
)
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
TABLES = ("plant", "controller", "reference", "disturbance", "simulation", "tuning", "robust")
REQUIRED_TABLES = ("plant", "controller", "simulation")


def _plant_class(name):
    from .plants import CartPole, ConicalTank, InvertedPendulum, VanDerPol

    return {
        "inverted_pendulum": InvertedPendulum,
        "cart_pole": CartPole,
        "van_der_pol": VanDerPol,
        "conical_tank": ConicalTank,
    }[name]


def _controller_class(name):
    from .control import CONTROLLERS

    return CONTROLLERS[name]


def _check_keys(table: dict, allowed, where: str, required=()):
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(
            f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} "
            f"in [{where}]; valid: {', '.join(allowed)}"
        )
    missing = [key for key in required if key not in table]
    if missing:
        raise ConfigError(f"missing key {', '.join(map(repr, missing))} in [{where}]")


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{where} must be finite, got {value}")
    return value


def _choice(value, valid, what: str) -> str:
    if value not in valid:
        raise ConfigError(f"unknown {what} {value!r}; valid: {', '.join(valid)}")
    return value


def _table(data: dict, name: str) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}] must be a table")
    return table


@dataclasses.dataclass(frozen=True)
class PlantSpec:
    name: str
    params: dict
    scale: dict
    motor: bool = False

    def plant(self):
        cls = _plant_class(self.name)
        return cls(motor=self.motor) if self.name == "cart_pole" else cls()

    def parameters(self, scale: dict | None = None):
        """The true plant's parameters: defaults, overrides, then the scale factors."""
        plant = self.plant()
        params = plant.default_params()._replace(**self.params)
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

    def controller(self):
        cls = _controller_class(self.name)
        kwargs = dict(alpha=self.alpha, switching=self.switching, boundary=self.boundary)
        if self.name == "pi_2smc_pd":
            kwargs["blend"] = self.blend
        return cls(**kwargs)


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

    # --- construction -------------------------------------------------------------------
    def build(self, scale: dict | None = None):
        """``(system, params, x0, config)`` ready for :func:`smcjax.simulate`."""
        from ._closed_loop import ClosedLoop
        from ._simulate import SimulationConfig

        sim = self.simulation
        system = ClosedLoop(
            plant=self.plant.plant(),
            controller=self.controller.controller(),
            reference=_build_reference(self.reference),
            disturbance=_build_disturbance(self.disturbance),
            u_limit=float("inf") if self.controller.u_limit is None else self.controller.u_limit,
            model=self._nominal_model(scale),
        )
        config = SimulationConfig(
            t1=sim.t1,
            dt=sim.dt,
            solver=sim.solver,
            mode=sim.mode,
            sample_time=sim.sample_time,
            band=sim.band,
            hf_tau=sim.hf_tau,
        )
        return system, self.plant.parameters(scale), tuple(sim.x0), config

    def _nominal_model(self, scale):
        """With scale factors, the controller's model keeps the unscaled parameters."""
        if not (self.plant.scale or scale):
            return None
        plant = self.plant.plant()
        nominal = plant.default_params()._replace(**self.plant.params)
        return plant.model_params(nominal)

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
        out = {
            "plant": {
                "name": self.plant.name,
                "params": self.plant.plant()
                .default_params()
                ._replace(**self.plant.params)
                ._asdict(),
                "scale": dict(self.plant.scale),
            },
            "controller": dataclasses.asdict(self.controller),
            "reference": self.reference.to_dict(),
            "disturbance": self.disturbance.to_dict(),
            "simulation": sim,
        }
        if self.plant.name == "cart_pole":
            out["plant"]["motor"] = self.plant.motor
        if self.controller.name != "pi_2smc_pd":
            del out["controller"]["blend"]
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


def _build_reference(spec: SignalSpec):
    from .signals import ConstantReference, SineReference, StepReference

    cls = {"constant": ConstantReference, "step": StepReference, "sine": SineReference}
    return cls[spec.kind](**spec.fields)


def _build_disturbance(spec: SignalSpec):
    from .signals import (
        ConstantDisturbance,
        NoDisturbance,
        PulseDisturbance,
        SineDisturbance,
        SumDisturbance,
    )

    if spec.kind == "sum":
        return SumDisturbance(tuple(_build_disturbance(t) for t in spec.fields["terms"]))
    cls = {
        "none": NoDisturbance,
        "constant": ConstantDisturbance,
        "sine": SineDisturbance,
        "pulse": PulseDisturbance,
    }
    return cls[spec.kind](**spec.fields)


def _parse_signal(table: dict, where: str, kinds: dict, default_kind: str) -> SignalSpec:
    kind = table.get("kind", default_kind)
    _choice(kind, tuple(kinds), f"{where} kind")
    defaults = kinds[kind]
    _check_keys(table, ("kind", *defaults), where)
    if kind == "sum":
        terms = table.get("terms", [])
        if not isinstance(terms, list) or not all(isinstance(t, dict) for t in terms):
            raise ConfigError(f"[{where}] terms must be a list of tables")
        nested = {k: v for k, v in kinds.items() if k != "sum"}
        return SignalSpec(
            "sum", {"terms": tuple(_parse_signal(t, where, nested, "none") for t in terms)}
        )
    fields = {
        key: _number(table.get(key, value), f"{where}.{key}") for key, value in defaults.items()
    }
    return SignalSpec(kind, fields)


def _parse_plant(table: dict) -> PlantSpec:
    _check_keys(table, ("name", "params", "scale", "motor"), "plant", required=("name",))
    name = _choice(table["name"], PLANT_NAMES, "plant")
    defaults = _plant_class(name)().default_params()._asdict()
    specs = {}
    for key in ("params", "scale"):
        values = table.get(key, {})
        if not isinstance(values, dict):
            raise ConfigError(f"[plant] {key} must be a table")
        unknown = sorted(set(values) - set(defaults))
        if unknown:
            raise ConfigError(
                f"unknown {name} parameter {', '.join(map(repr, unknown))} in [plant] {key}; "
                f"valid: {', '.join(defaults)}"
            )
        specs[key] = {k: _number(v, f"plant.{key}.{k}") for k, v in values.items()}
    for k, v in specs["scale"].items():
        if v <= 0:
            raise ConfigError(f"plant.scale.{k} must be a positive factor, got {v}")
    motor = table.get("motor", False)
    if not isinstance(motor, bool) or (motor and name != "cart_pole"):
        raise ConfigError("[plant] motor must be true or false, and only for cart_pole")
    return PlantSpec(name=name, params=specs["params"], scale=specs["scale"], motor=motor)


def _parse_controller(table: dict, plant: PlantSpec) -> ControllerSpec:
    allowed = ("name", "gains", "alpha", "switching", "boundary", "u_limit", "blend")
    _check_keys(table, allowed, "controller", required=("name",))
    name = _choice(table["name"], CONTROLLER_NAMES, "controller")
    cls = _controller_class(name)
    plant_cls = _plant_class(plant.name)
    if plant_cls.relative_degree not in cls.relative_degrees:
        hint = "pi_smc" if plant_cls.relative_degree == 1 else "pid_smc"
        raise ConfigError(
            f"controller {name!r} needs a plant of relative degree "
            f"{' or '.join(map(str, cls.relative_degrees))}; {plant.name} has relative degree "
            f"{plant_cls.relative_degree} (use {hint!r})"
        )
    if "blend" in table and name != "pi_2smc_pd":
        raise ConfigError("[controller] blend is a setting of pi_2smc_pd only")
    gains = table.get("gains", {})
    if not isinstance(gains, dict):
        raise ConfigError("[controller] gains must be a table")
    unknown = sorted(set(gains) - set(cls.gain_names))
    if unknown:
        raise ConfigError(
            f"unknown gain {', '.join(map(repr, unknown))} for controller {name!r}; "
            f"valid: {', '.join(cls.gain_names) or '(none)'}"
        )
    missing = [g for g in cls.gain_names if g not in gains]
    if missing:
        raise ConfigError(f"missing gain {', '.join(map(repr, missing))} for controller {name!r}")
    gains = {g: _number(gains[g], f"controller.gains.{g}") for g in cls.gain_names}
    check_gains(name, gains)
    if name == "pid" and plant_cls.relative_degree == 1 and gains["Kd"] != 0:
        raise ConfigError(f"pid on {plant.name} (relative degree 1) needs Kd = 0")
    alpha = _number(table.get("alpha", 0.5), "controller.alpha")
    if not 0.0 <= alpha <= 2.0:
        raise ConfigError(f"controller.alpha must be in [0, 2] (3.16), got {alpha}")
    from .sliding import SWITCHING_FUNCTIONS

    switching = _choice(table.get("switching", "sat"), tuple(SWITCHING_FUNCTIONS), "switching")
    boundary = _number(table.get("boundary", 0.05), "controller.boundary")
    if boundary <= 0:
        raise ConfigError(f"controller.boundary (phi) must be positive, got {boundary}")
    u_limit = table.get("u_limit")
    if u_limit is not None:
        u_limit = _number(u_limit, "controller.u_limit")
        if u_limit <= 0:
            raise ConfigError(f"controller.u_limit must be positive, got {u_limit}")
    blend = _number(table.get("blend", 0.5), "controller.blend")
    if not 0.0 <= blend <= 1.0:
        raise ConfigError(f"controller.blend must be in [0, 1], got {blend}")
    return ControllerSpec(name, gains, alpha, switching, boundary, u_limit, blend)


def check_gains(controller: str, gains: dict) -> None:
    """Gains must be finite; divisors strictly positive, the others non-negative."""
    cls = _controller_class(controller)
    for g, value in gains.items():
        if not math.isfinite(value):
            raise ConfigError(f"gain {g} must be finite, got {value}")
        if g in cls.positive_gains and value <= 0:
            raise ConfigError(f"gain {g} of {controller} must be positive, got {value}")
        if value < 0:
            raise ConfigError(f"gain {g} of {controller} must be non-negative, got {value}")
        lo, hi = cls.gain_intervals.get(g, (-math.inf, math.inf))
        if not lo < value < hi:
            raise ConfigError(f"gain {g} of {controller} must be in ({lo:g}, {hi:g}), got {value}")


def _parse_simulation(table: dict, plant: PlantSpec) -> SimulationSpec:
    allowed = ("t1", "dt", "x0", "solver", "mode", "sample_time", "band", "hf_tau")
    _check_keys(table, allowed, "simulation", required=("t1", "dt"))
    from ._simulate import MODES
    from ._solvers import SOLVERS

    t1 = _number(table["t1"], "simulation.t1")
    dt = _number(table["dt"], "simulation.dt")
    if t1 <= 0:
        raise ConfigError(f"simulation.t1 must be positive, got {t1}")
    if dt <= 0:
        raise ConfigError(f"simulation.dt must be positive, got {dt}")
    if dt > t1:
        raise ConfigError(f"simulation.dt ({dt}) must not exceed t1 ({t1})")
    plant_obj = plant.plant()
    x0 = table.get("x0", list(plant_obj.default_x0()))
    if not isinstance(x0, list):
        raise ConfigError("simulation.x0 must be a list of numbers")
    if len(x0) != len(plant_obj.state_names):
        raise ConfigError(
            f"simulation.x0 has {len(x0)} values; {plant.name} has "
            f"{len(plant_obj.state_names)} states ({', '.join(plant_obj.state_names)})"
        )
    x0 = tuple(_number(v, "simulation.x0") for v in x0)
    if plant.name == "conical_tank":
        height = plant.parameters().H
        if not 0.0 <= x0[0] <= height:
            raise ConfigError(
                f"simulation.x0: the tank's initial level {x0[0]} cm must be in [0, {height}] cm"
            )
    solver = _choice(table.get("solver", "rk4"), SOLVERS, "solver")
    mode = _choice(table.get("mode", "continuous"), MODES, "mode")
    sample_time = table.get("sample_time")
    sample_time = None if sample_time is None else _number(sample_time, "simulation.sample_time")
    band = _number(table.get("band", 0.02), "simulation.band")
    hf_tau = _number(table.get("hf_tau", 0.1), "simulation.hf_tau")
    spec = SimulationSpec(t1, dt, x0, solver, mode, sample_time, band, hf_tau)
    from ._simulate import SimulationConfig

    SimulationConfig(t1=t1, dt=dt, solver=solver, mode=mode, sample_time=sample_time)
    return spec


def _parse_tuning(table: dict, controller: ControllerSpec) -> TuningSpec:
    from ._cost import OBJECTIVES, WEIGHTED_TERMS

    _check_keys(table, ("bounds", "objective", "log_scale", "weights"), "tuning")
    bounds = table.get("bounds", {})
    if not isinstance(bounds, dict):
        raise ConfigError("[tuning] bounds must be a table of [lo, hi] pairs")
    cls = _controller_class(controller.name)
    parsed = {}
    for name, pair in bounds.items():
        if name not in cls.gain_names:
            raise ConfigError(
                f"tuning bounds name gain {name!r}, which controller {controller.name!r} does "
                f"not have; valid: {', '.join(cls.gain_names) or '(none)'}"
            )
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"tuning.bounds.{name} must be [lo, hi]")
        lo, hi = (_number(v, f"tuning.bounds.{name}") for v in pair)
        if lo >= hi:
            raise ConfigError(f"tuning.bounds.{name}: lo ({lo}) must be below hi ({hi})")
        if name in cls.positive_gains and lo <= 0:
            raise ConfigError(f"tuning.bounds.{name}: gain {name} must stay positive, lo = {lo}")
        if lo < 0:
            raise ConfigError(f"tuning.bounds.{name}: gains are non-negative, lo = {lo}")
        check_gains(controller.name, {name: lo})
        check_gains(controller.name, {name: hi})
        parsed[name] = (lo, hi)
    objective = _choice(table.get("objective", "ise"), OBJECTIVES, "objective")
    log_scale = table.get("log_scale", [])
    if isinstance(log_scale, bool):
        log_scale = list(parsed) if log_scale else []
    if not isinstance(log_scale, list):
        raise ConfigError("tuning.log_scale must be true, false or a list of gain names")
    for name in log_scale:
        if name not in parsed:
            raise ConfigError(
                f"tuning.log_scale names {name!r}, which has no bounds; valid: {', '.join(parsed)}"
            )
        if parsed[name][0] <= 0:
            raise ConfigError(f"tuning.log_scale: {name} needs lo > 0 for a log scale")
    weights = table.get("weights", {})
    if not isinstance(weights, dict):
        raise ConfigError("[tuning] weights must be a table")
    unknown = sorted(set(weights) - set(WEIGHTED_TERMS))
    if unknown:
        raise ConfigError(
            f"unknown tuning weight {', '.join(map(repr, unknown))}; valid: "
            f"{', '.join(WEIGHTED_TERMS)}"
        )
    weights = {k: _number(v, f"tuning.weights.{k}") for k, v in weights.items()}
    return TuningSpec(parsed, objective, tuple(log_scale), weights)


def _check_feasible_reference(plant: PlantSpec, reference: SignalSpec) -> None:
    """A tank set-point must lie in [0, H] and below what the largest inflow can hold."""
    if plant.name != "conical_tank":
        return
    tank = plant.plant()
    params = plant.parameters()
    f = reference.fields
    if reference.kind == "constant":
        levels = [f["value"]]
    elif reference.kind == "step":
        levels = [f["initial"], f["final"]]
    else:
        levels = [f["offset"] - abs(f["amplitude"]), f["offset"] + abs(f["amplitude"])]
    reachable = tank.max_holdable_level(params)
    for level in levels:
        if level < 0:
            raise ConfigError(f"tank set-point {level} cm is below 0 cm")
        if level > params.H:
            raise ConfigError(
                f"tank set-point {level} cm is above the tank's height {params.H} cm"
            )
        if level > reachable:
            raise ConfigError(
                f"tank set-point {level} cm cannot be held: the largest inflow "
                f"F_in_max = {params.F_in_max:.4g} cm^3/s holds at most {reachable:.4g} cm "
                f"(F_in_max/discharge)^2"
            )


def scenario_from_dict(data: dict, source: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the TOML's tables, or GAINS.json's scenario)."""
    if not isinstance(data, dict):
        raise ConfigError("a scenario must be a table")
    unknown = sorted(set(data) - set(TABLES))
    if unknown:
        raise ConfigError(
            f"unknown table {', '.join(f'[{u}]' for u in unknown)}; valid: "
            f"{', '.join(f'[{t}]' for t in TABLES)}"
        )
    missing = [t for t in REQUIRED_TABLES if t not in data]
    if missing:
        raise ConfigError(f"missing table {', '.join(f'[{m}]' for m in missing)}")
    plant = _parse_plant(_table(data, "plant"))
    controller = _parse_controller(_table(data, "controller"), plant)
    reference = _parse_signal(_table(data, "reference"), "reference", REFERENCE_FIELDS, "constant")
    disturbance = _parse_signal(
        _table(data, "disturbance"), "disturbance", DISTURBANCE_FIELDS, "none"
    )
    simulation = _parse_simulation(_table(data, "simulation"), plant)
    _check_pulse_width(disturbance, simulation.dt)
    _check_feasible_reference(plant, reference)
    tuning = _parse_tuning(_table(data, "tuning"), controller)
    from ._robust import parse_robust

    robust = parse_robust(_table(data, "robust"), plant, simulation)
    return Scenario(plant, controller, reference, disturbance, simulation, tuning, robust, source)


def _check_pulse_width(spec: SignalSpec, dt: float) -> None:
    if spec.kind == "sum":
        for term in spec.fields["terms"]:
            _check_pulse_width(term, dt)
    elif spec.kind == "pulse" and spec.fields["width"] < dt:
        raise ConfigError(
            f"disturbance pulse width {spec.fields['width']} s is shorter than dt = {dt} s; "
            "a fixed-step solver would miss it"
        )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"cannot read scenario {str(path)!r}: {err.strerror}") from None
    try:
        data: dict[str, Any] = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"malformed TOML in {str(path)!r}: {err}") from None
    return scenario_from_dict(data, source=str(path))
