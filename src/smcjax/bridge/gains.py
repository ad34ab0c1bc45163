"""Load and validate a gains file written by ``smcjax tune`` (schema ``smcjax.gains/1``).

The document is read and validated by the shared schema (:mod:`smcjax._spec.schema`, JAX-free),
exactly as ``smcjax simulate --gains`` and ``smcjax refine`` read it; this module keeps what
is particular to the bridge. The bridge only runs the conical tank under the PI-type
sliding-mode law of the thesis's chapter 5, so a file for any other plant or controller, or
with a sine reference, is refused. Every refusal is a :class:`smcjax._spec.errors.ConfigError`
whose message is one line, starting with the file's name, naming the problem and, where
there is a fixed set, the valid choices.

The file's ``gains`` object holds the tuned gains; ``scenario`` is the scenario they were
tuned on and supplies the tank's parameters, the law's settings, the reference and the
sample time. ``scenario`` and each of its sections may be left out, in which case the
documented defaults below apply (Table 5.1 and the thesis's chapter 5 settings).

``[plant] scale`` has the core's meaning: it scales the true plant (the rig simulated by
``--io sim``, :attr:`GainsFile.plant`) only; the law's model (:attr:`GainsFile.model`) keeps
the nominal parameters, without the leak, which the controller never knows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._spec.errors import ConfigError
from .._spec.parameters import ConicalTankParams
from .._spec.registry import CONTROLLERS, ESTIMATORS
from .._spec.schema import (
    GAINS_SCHEMA,
    REFERENCE_FIELDS,
    ControllerSpec,
    EstimatorSpec,
    SensorSpec,
    check_gains_envelope,
    document_gains,
    read_json,
)
from .._spec.schema import scenario_from_dict as _scenario_from_dict
from .._spec.tank import check_setpoint as tank_check_setpoint
from .._spec.tank import holdable_level, tank_model_params
from .._spec.text import cut, quoted

SCHEMA = GAINS_SCHEMA
PLANT_NAME = "conical_tank"
CONTROLLER_NAME = "pi_smc"
REFERENCE_KINDS = ("constant", "step")
#: The ``[estimator] kind`` values the bridge runs: the built-in estimators, which have NumPy
#: twins (``smcjax.bridge.feedback``). A user's ``"module:attribute"`` estimator, a
#: registered one or an entry point is JAX code.
BRIDGE_ESTIMATORS = ("none", *ESTIMATORS)
#: The ``[simulation]`` the bridge assumes for a file without one: chapter 5's sampled loop.
DEFAULT_SIMULATION = {"t1": 200.0, "dt": 0.01, "x0": [10.0], "sample_time": 0.1}

TankParams = dataclasses.make_dataclass(
    "TankParams",
    [
        (name, float, field(default=default))
        for name, default in ConicalTankParams._field_defaults.items()
    ],
    frozen=True,
    namespace={
        "max_holdable_level": property(
            lambda self: holdable_level(self, leak=False),
            doc="The highest level the largest inflow can hold, min(H, (F_in_max/discharge)^2).",
        ),
        "__module__": __name__,
    },
)
TankParams.__doc__ = (
    "The conical tank's parameters, in cm and s: the fields, defaults and meaning of "
    ":class:`smcjax.plants.ConicalTankParams` (Table 5.1), as a frozen dataclass."
)


def check_bridge_estimator(kind: Any, source: str) -> None:
    """Refuse, before the schema imports it, an estimator the bridge cannot run (one line)."""
    if isinstance(kind, str) and kind not in BRIDGE_ESTIMATORS:
        raise ConfigError(
            f"{source}: estimator {cut(quoted(kind))} cannot run in the tank bridge, which "
            "runs the built-in estimators only (a user estimator is JAX code); valid: "
            f"{', '.join(BRIDGE_ESTIMATORS)}"
        )


def _tank(params) -> TankParams:
    return TankParams(**{k: float(v) for k, v in params._asdict().items()})


@dataclass(frozen=True)
class PiSmcGains:
    """Gains of the PI-type sliding-mode law (5.8)-(5.9): s = Kp e + Ki I, k and ksc of (3.16)."""

    Kp: float
    Ki: float
    k: float
    ksc: float


@dataclass(frozen=True)
class PiSmcSettings:
    """The law's static settings; the defaults are the core's (``ControllerSpec``, a
    scenario's ``[controller]``).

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

    alpha: float = ControllerSpec.alpha
    switching: str = ControllerSpec.switching
    boundary: float = ControllerSpec.boundary
    u_limit: float | None = ControllerSpec.u_limit


@dataclass(frozen=True)
class Reference:
    """The level set-point h_d(t) [cm]: constant, or a step from ``initial`` to ``final``.

    A step takes its final value at t >= time, as the JAX core does. The defaults are the
    scenario schema's (``REFERENCE_FIELDS`` of :mod:`smcjax._spec.schema`): a constant 0, a
    step from 0 to 1 at t = 0.
    """

    kind: str = "constant"
    value: float = REFERENCE_FIELDS["constant"]["value"]
    initial: float = REFERENCE_FIELDS["step"]["initial"]
    final: float = REFERENCE_FIELDS["step"]["final"]
    time: float = REFERENCE_FIELDS["step"]["time"]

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

    t1: float = DEFAULT_SIMULATION["t1"]
    dt: float = DEFAULT_SIMULATION["dt"]
    x0: float = DEFAULT_SIMULATION["x0"][0]
    sample_time: float = DEFAULT_SIMULATION["sample_time"]
    mode: str = "sampled"

    @property
    def substeps(self) -> int:
        """m = Ts / dt, the number of plant steps per controller sample."""
        return round(self.sample_time / self.dt)


@dataclass(frozen=True)
class GainsFile:
    """A validated gains file: the tuned gains and the scenario they were tuned on.

    ``plant`` is the true tank (``[plant] scale`` applied), ``model`` the law's model of it
    (the nominal parameters, no leak). ``sensor`` and ``estimator`` are the scenario's
    validated ``[sensor]`` and ``[estimator]`` (None where it has none), which
    ``smcjax.bridge.feedback`` runs.
    """

    gains: PiSmcGains
    settings: PiSmcSettings = field(default_factory=PiSmcSettings)
    plant: TankParams = field(default_factory=TankParams)
    reference: Reference = field(default_factory=Reference)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    source: str = "GAINS.json"
    metadata: dict[str, Any] = field(default_factory=dict)
    model: TankParams | None = None
    sensor: SensorSpec | None = None
    estimator: EstimatorSpec | None = None

    def __post_init__(self):
        if self.model is None:
            object.__setattr__(self, "model", self.plant)

    @property
    def output_limits(self) -> tuple[float, float]:
        """The law's output range: the true tank's [0, F_in_max], within +-u_limit."""
        lo, hi = 0.0, self.plant.F_in_max
        if self.settings.u_limit is not None:
            lo, hi = max(lo, -self.settings.u_limit), min(hi, self.settings.u_limit)
        return lo, hi

    def run_reference(self, setpoint: float | None = None) -> Reference:
        """The set-point a run follows: a constant ``setpoint`` [cm], else the file's reference.

        Every level it takes must be one the true tank can hold (:func:`check_setpoint`).

        Raises
        ------
        ConfigError
            ``setpoint`` (``--setpoint``) or a level of the file's reference is out of reach.
        """
        if setpoint is not None:
            return Reference.constant(check_setpoint(setpoint, self.plant, what="--setpoint"))
        for level in self.reference.levels():
            try:
                check_setpoint(level, self.plant, what=f"{self.source}: reference level")
            except ConfigError as exc:
                raise ConfigError(f"{exc} (or give --setpoint)") from None
        return self.reference

    def sampling_notes(self, period: float) -> list[str]:
        """What differs between a loop sampled every ``period`` s and the tuning's loop.

        The gains were tuned at the scenario's sample time, in its mode; a loop at another
        period, or gains tuned in continuous mode, may behave otherwise. Empty when neither.
        """
        sim = self.simulation
        notes = []
        if abs(period - sim.sample_time) > 1e-12 * period:
            notes.append(
                f"period {period:g} s differs from the sample time the gains were tuned at "
                f"({sim.sample_time:g} s)"
            )
        if sim.mode != "sampled":
            notes.append(
                f"the gains were tuned in {sim.mode} mode; this loop samples every "
                f'{period:g} s (tune with mode = "sampled" for gains meant for it)'
            )
        return notes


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
        The file is missing, not UTF-8 JSON, or not a valid ``smcjax.gains/1`` file for the
        conical tank under ``pi_smc``.
    """
    return parse_gains(read_json(path, "gains file"), source=cut(str(path)))


def _section(parent: dict, key: str, source: str, prefix: str) -> dict:
    value = parent.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{source}: {prefix}{key} must be an object, got {type(value).__name__}")
    return value


def _refuse_unsupported(document: dict, scenario: dict, source: str) -> None:
    plant_name = _section(scenario, "plant", source, "scenario.").get("name", PLANT_NAME)
    if plant_name != PLANT_NAME:
        raise ConfigError(
            f"{source}: plant {cut(repr(plant_name))} is not supported by the tank bridge; "
            f"valid: {PLANT_NAME}"
        )
    controller = _section(scenario, "controller", source, "scenario.")
    for where, name in (
        ("controller", document.get("controller")),
        ("scenario.controller.name", controller.get("name", CONTROLLER_NAME)),
    ):
        if name != CONTROLLER_NAME:
            shown = "missing" if name is None else cut(repr(name))
            raise ConfigError(
                f"{source}: {where} is {shown}, not supported by the tank bridge; "
                f"valid: {CONTROLLER_NAME}"
            )
    estimator = _section(scenario, "estimator", source, "scenario.")
    check_bridge_estimator(estimator.get("kind"), source)
    kind = _section(scenario, "reference", source, "scenario.").get("kind", "constant")
    if kind not in REFERENCE_KINDS:
        raise ConfigError(
            f"{source}: reference kind {cut(repr(kind))} is not supported by the tank bridge; "
            f"valid: {', '.join(REFERENCE_KINDS)} (or give --setpoint)"
        )


def _with_defaults(scenario: dict, gains: dict, source: str) -> dict:
    """The scenario with the bridge's defaults for what a hand-written file leaves out."""
    data = {key: value for key, value in scenario.items() if value is not None}
    plant = dict(_section(scenario, "plant", source, "scenario."))
    plant.setdefault("name", PLANT_NAME)
    plant = {k: v for k, v in plant.items() if v is not None}
    controller = dict(_section(scenario, "controller", source, "scenario."))
    controller.setdefault("name", CONTROLLER_NAME)
    controller["gains"] = gains
    simulation = _section(scenario, "simulation", source, "scenario.")
    simulation = (
        {**DEFAULT_SIMULATION, "mode": "sampled"}
        if not simulation
        else {
            "t1": DEFAULT_SIMULATION["t1"],
            "dt": DEFAULT_SIMULATION["dt"],
            **simulation,
        }
    )
    data.update(plant=plant, controller=controller, simulation=simulation)
    return data


def parse_gains(document: Any, *, source: str = "GAINS.json") -> GainsFile:
    """Validate an already parsed gains document (see :func:`load_gains`)."""
    check_gains_envelope(document, source)
    scenario = _section(document, "scenario", source, "")
    _refuse_unsupported(document, scenario, source)
    gains = document_gains(document, CONTROLLERS[CONTROLLER_NAME], source)
    try:
        spec = _scenario_from_dict(_with_defaults(scenario, gains, source))
    except ConfigError as err:
        raise ConfigError(f"{source}: scenario: {err}") from None
    sim = spec.simulation
    sample_time = sim.dt if sim.sample_time is None else sim.sample_time
    m = round(sample_time / sim.dt)
    if m < 1 or abs(m * sim.dt - sample_time) > 1e-9 * sample_time:
        raise ConfigError(
            f"{source}: scenario.simulation.sample_time {sample_time:g} s must be a whole "
            f"multiple of dt {sim.dt:g} s"
        )
    ref = spec.reference
    reference = (
        Reference.constant(ref.fields["value"])
        if ref.kind == "constant"
        else Reference(kind="step", **ref.fields)
    )
    law = spec.controller
    metadata = {
        key: document[key]
        for key in ("smcjax_version", "cost", "objective", "algorithm", "seed")
        if key in document
    }
    return GainsFile(
        gains=PiSmcGains(**gains),
        settings=PiSmcSettings(law.alpha, law.switching, law.boundary, law.u_limit),
        plant=_tank(spec.plant.parameters()),
        reference=reference,
        simulation=SimulationSettings(sim.t1, sim.dt, sim.x0[0], sample_time, sim.mode),
        source=source,
        metadata=metadata,
        model=_tank(tank_model_params(spec.plant.nominal())),
        sensor=spec.sensor,
        estimator=spec.estimator,
    )


def check_setpoint(level: float, plant: TankParams, *, what: str = "setpoint") -> float:
    """Refuse a set-point the tank cannot hold: below 0, above H, or above
    (F_in_max/discharge)^2, the level at which the full inflow equals the outflow (5.5); the
    message gives the reachable range (the schema's rule, ``smcjax._spec.tank``).

    Returns
    -------
    float
        ``level`` as a float.
    """
    return tank_check_setpoint(level, plant, leak=False, what=what)
