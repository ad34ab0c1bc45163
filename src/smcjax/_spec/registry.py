"""Where names become objects: the registry of plants and controllers.

JAX-free. Each entry holds what the scenario schema needs to validate a document (parameter
names, defaults and rules, state names, relative degree, gain names and their rules, settings,
the plant's or law's own scenario checks) and where the class lives; the class, and with it
JAX, is imported only when a closed loop is built. The JAX classes take their class attributes
from these entries (``class VanDerPol(AbstractPlant, entry="van_der_pol")``), so every fact is
written once.

A built-in plant or controller is its module plus one entry in :data:`PLANTS` or
:data:`CONTROLLERS` (docs/extending.md). Users add their own with :func:`register_plant` /
:func:`register_controller`, through the ``smcjax.plants`` / ``smcjax.controllers``
entry-point groups of an installed package, or by naming ``"module:attribute"`` in a
scenario.
"""

import dataclasses
import importlib
import importlib.metadata
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

from . import tank
from .errors import ConfigError
from .parameters import CartPoleParams, ConicalTankParams, PendulumParams, VanDerPolParams
from .text import cut, quoted
from .user_code import call_user_code, load_attribute

PARAMETER_RULES = ("positive", "non-negative", "nonzero")


def parameter_record(name: str, defaults: Mapping[str, float], doc: str = "") -> type:
    """A NamedTuple class of float fields with these defaults (a plant's parameters)."""
    record = NamedTuple(name, [(field, float) for field in defaults])
    record.__new__.__defaults__ = tuple(float(v) for v in defaults.values())
    record.__doc__ = (
        doc or f"Parameters: {', '.join(f'{k} = {v:g}' for k, v in defaults.items())}."
    )
    record.__module__ = "smcjax.plants"
    return record


@dataclasses.dataclass(frozen=True)
class PlantInfo:
    """What the schema knows of a plant without importing it.

    Attributes
    ----------
    name : str
        The scenario name (``[plant] name``).
    target : str or object
        ``"module:attribute"`` of the class (built-ins), or the plant class or instance.
    params : type or mapping
        The NamedTuple class of its parameters, whose defaults are the documented values; or
        a mapping of parameter names to default values, from which the entry makes that class
        (``<Name>Params``).
    states : tuple of str
        The display state's components (the CSV columns), in order.
    relative_degree : int
        Relative degree of the controlled output.
    x0 : tuple of float
        The default initial state, in display coordinates.
    input_sign : float
        Sign of G near the operating point.
    rules : mapping
        Parameter -> ``positive``, ``non-negative`` or ``nonzero``: what the physics needs (a
        zero mass divides by zero in the model, a negative one describes no real plant).
    options : mapping
        Keys of ``[plant]`` besides name/params/scale, with their defaults (cart_pole's
        ``motor``); passed to the class.
    check_state : callable, optional
        ``(params, x0) -> None``, raising ConfigError for an initial state the plant cannot
        start from (the tank's level outside [0, H]).
    check_reference : callable, optional
        ``(params, levels, t1) -> None``, raising ConfigError for reference levels the plant
        cannot hold (the tank's inflow limit).
    defaults : NamedTuple, optional
        The default parameters when ``params()`` does not give them (a user's plant).
    derivatives : mapping of str to str
        State -> the state it is the time derivative of (the pendulum's omega of theta), in
        display coordinates: how an estimator fills an unmeasured state from a measured one.
        Default: the normal form, each state the derivative of the one before.
    outputs : tuple of str
        The controlled outputs' states (one per channel; the SISO plants' first state by
        default), whose relative degrees are ``relative_degrees``.
    subsystems : tuple of (str, str), optional
        An underactuated plant's subsystems driven by its one input, each a (position, rate)
        pair of states, the output's first (the crane's cart, then its swing); the plant's
        ``subsystem_terms(x, p)`` gives each one's (f_i, b_i). What ``hierarchical_smc``
        needs; None for a plant without that structure.
    """

    name: str
    target: Any
    params: Any
    states: tuple
    relative_degree: int
    x0: tuple
    input_sign: float = 1.0
    rules: Mapping = dataclasses.field(default_factory=dict)
    options: Mapping = dataclasses.field(default_factory=dict)
    check_state: Callable | None = None
    check_reference: Callable | None = None
    defaults: Any = None
    derivatives: Mapping | None = None
    outputs: tuple | None = None
    subsystems: tuple | None = None

    def __post_init__(self):
        if isinstance(self.params, Mapping):
            title = "".join(part.title() for part in self.name.split("_"))
            object.__setattr__(self, "params", parameter_record(f"{title}Params", self.params))
        if self.rules and not (
            set(self.rules) <= set(self.params._fields)
            and set(self.rules.values()) <= set(PARAMETER_RULES)
        ):
            raise ValueError(f"plant entry {self.name!r}: rules {dict(self.rules)} are malformed")
        if self.derivatives is None:
            chain = dict(zip(self.states[1:], self.states[:-1], strict=False))
            object.__setattr__(self, "derivatives", MappingProxyType(chain))
        if self.outputs is None:
            object.__setattr__(self, "outputs", self.states[:1])
        known = set(self.states)
        if self.subsystems is not None and not (
            len(self.subsystems) == 2
            and all(len(pair) == 2 and set(pair) <= known for pair in self.subsystems)
        ):
            raise ValueError(
                f"plant entry {self.name!r}: subsystems {self.subsystems} must be two "
                f"(position, rate) pairs of its states ({', '.join(self.states)})"
            )
        if not (
            set(self.derivatives) <= known
            and set(self.derivatives.values()) <= known
            and set(self.outputs) <= known
        ):
            raise ValueError(
                f"plant entry {self.name!r}: derivatives {dict(self.derivatives)} or outputs "
                f"{self.outputs} name a state it does not have ({', '.join(self.states)})"
            )

    @property
    def relative_degrees(self) -> tuple:
        """The relative degree of each output (SISO: ``(relative_degree,)``)."""
        return (self.relative_degree,) * len(self.outputs)

    def class_attributes(self) -> tuple:
        """``(name, state_names, relative_degree, input_sign)`` for the plant's class body."""
        return self.name, self.states, self.relative_degree, self.input_sign

    def default_params(self):
        return self.params() if self.defaults is None else self.defaults

    def load(self):
        """The plant class or instance (imports its module)."""
        return _resolve(self.target)

    def build(self, **options):
        """The plant object (imports its module)."""
        target = self.load()
        return target(**options) if isinstance(target, type) else target


@dataclasses.dataclass(frozen=True)
class Setting:
    """A ``[controller]`` setting of one law: its default and the closed interval it must lie
    in (pi_2smc_pd's ``blend``), or, for a setting that names a choice, its ``choices`` (the
    sign-type laws' ``discretisation``). A choice at its default is left out of the resolved
    document, so that documents written before the setting existed read the same."""

    default: float | str
    lo: float = -math.inf
    hi: float = math.inf
    choices: tuple = ()


@dataclasses.dataclass(frozen=True)
class ControllerInfo:
    """What the schema knows of a controller without importing it.

    Attributes
    ----------
    name : str
    target : str or type
        ``"module:attribute"`` of the class (built-ins), or the class.
    gain_names : tuple of str
        The gains the law needs, in the tuner's order.
    positive_gains : tuple of str
        Gains that must be strictly positive (divisors, or terms the stability proof needs);
        the others must be >= 0.
    relative_degrees : tuple of int
        Plant relative degrees the law is defined for.
    default_gains : mapping
        The thesis's values where it prints them, else smcjax's choice (said in the law's
        docstring).
    gain_intervals : mapping of str to (lo, hi)
        Gains that must lie in the open interval lo < gain < hi (the terminal surface's
        exponent 1 < gamma < 2), checked with ``positive_gains``.
    settings : mapping of str to Setting
        The law's own ``[controller]`` settings besides alpha, switching, boundary and u_limit,
        passed to the class.
    switching : str
        The default switching function (``sat``; the super-twisting algorithm's is ``sign``,
        the function that makes it the algorithm).
    check_gains : callable, optional
        ``(gains, relative_degree) -> None``: the law's own rule on its gains for a plant of
        that relative degree (the PID's Kd = 0 on a first-order plant).
    sampled_gain_intervals : callable, optional
        For a discrete-time law, which runs in mode ``sampled`` only: ``sample_time ->
        {gain: (lo, hi)}``, the open intervals its gains must lie in at that sample time
        (Gao's 0 < q T < 1), checked like ``gain_intervals``.
    needs_subsystems : bool
        The law reads the plant's two subsystems (``PlantInfo.subsystems``): a plant without
        them is refused at load (``hierarchical_smc``).
    """

    name: str
    target: Any
    gain_names: tuple
    positive_gains: tuple = ()
    relative_degrees: tuple = (2,)
    default_gains: Mapping = dataclasses.field(default_factory=dict)
    gain_intervals: Mapping = dataclasses.field(default_factory=dict)
    settings: Mapping = dataclasses.field(default_factory=dict)
    switching: str = "sat"
    check_gains: Callable | None = None
    sampled_gain_intervals: Callable | None = None
    needs_subsystems: bool = False

    def class_attributes(self) -> tuple:
        """``(name, gain_names, positive_gains, relative_degrees, default_gains,
        gain_intervals)`` for the law's class body."""
        return (
            self.name,
            self.gain_names,
            self.positive_gains,
            self.relative_degrees,
            dict(self.default_gains),
            dict(self.gain_intervals),
        )

    def load(self) -> type:
        """The controller class (imports its module)."""
        return _resolve(self.target)

    def build(self, **settings):
        """The controller object with these settings (alpha, switching, boundary, ...)."""
        return self.load()(**settings)


def _table(*entries) -> dict:
    return {entry.name: entry for entry in entries}


_PI = 3.141592653589793
_MECHANICS = {"M": "positive", "m": "positive", "I": "non-negative", "l": "positive"}
_MECHANICS |= {"b": "non-negative", "g_min": "positive"}
_MOTOR = dict.fromkeys(("Kt", "Km", "Kg", "r_m", "R_m", "eta_g", "eta_m"), "positive")
_TANK = dict.fromkeys(("R", "H", "discharge", "F_in_max"), "positive")
_TANK |= dict.fromkeys(("leak", "leak_start"), "non-negative")


def _levitation_gap(params, x0) -> None:
    """magnetic_levitation's state check: the coil's pull c u / (a + x)^2 needs a + x0 > 0."""
    if not params.a + x0[0] > 0.0:
        raise ConfigError(
            f"simulation.x0: magnetic_levitation's gap a + x = {params.a + x0[0]:g} m must be "
            "positive (the ball below the coil)"
        )


PLANTS: dict[str, PlantInfo] = _table(
    PlantInfo(
        "inverted_pendulum",
        "smcjax.plants.inverted_pendulum:InvertedPendulum",
        PendulumParams,
        ("theta", "omega"),
        2,
        (_PI / 60, 0.0),
        -1.0,
        _MECHANICS,
    ),
    PlantInfo(
        "cart_pole",
        "smcjax.plants.cart_pole:CartPole",
        CartPoleParams,
        ("x", "v", "theta", "omega"),
        2,
        (0.0, 0.0, _PI / 60, 0.0),
        -1.0,
        _MECHANICS | _MOTOR,
        MappingProxyType({"motor": False}),
        derivatives=MappingProxyType({"v": "x", "omega": "theta"}),
        outputs=("theta",),
    ),
    PlantInfo(
        "van_der_pol",
        "smcjax.plants.van_der_pol:VanDerPol",
        VanDerPolParams,
        ("x1", "x2"),
        2,
        (_PI / 60, 0.0),
        rules={"b": "nonzero"},
    ),
    PlantInfo(
        "conical_tank",
        "smcjax.plants.conical_tank:ConicalTank",
        ConicalTankParams,
        ("h",),
        1,
        (10.0,),
        rules=_TANK,
        check_state=tank.check_initial_level,
        check_reference=tank.check_reference_levels,
    ),
    # Beyond the thesis: a new built-in plant is its file and one entry (docs/extending.md).
    PlantInfo(
        "double_integrator",
        "smcjax.plants.double_integrator:DoubleIntegrator",
        {"m": 1.0},
        ("y", "v"),
        2,
        (1.0, 0.0),
        rules={"m": "positive"},
    ),
    # The DC motor position loop (the user-plant example examples/dc_motor.py, built in).
    PlantInfo(
        "dc_motor",
        "smcjax.plants.dc_motor:DCMotor",
        {"J": 0.01, "b": 0.1, "K": 0.05, "R": 1.0, "mgl": 0.05},
        ("theta", "omega"),
        2,
        (0.0, 0.0),
        rules=dict.fromkeys(("J", "K", "R"), "positive")
        | dict.fromkeys(("b", "mgl"), "non-negative"),
    ),
    # Relative degree 3: the armature current lags the voltage (the higher-order laws' plant).
    PlantInfo(
        "dc_motor_lag",
        "smcjax.plants.dc_motor_lag:DCMotorLag",
        {"J": 0.01, "b": 0.1, "K": 0.05, "R": 1.0, "L": 0.05, "mgl": 0.05},
        ("theta", "omega", "i"),
        3,
        (0.0, 0.0, 0.0),
        rules=dict.fromkeys(("J", "K", "R", "L"), "positive")
        | dict.fromkeys(("b", "mgl"), "non-negative"),
        derivatives=MappingProxyType({"omega": "theta"}),
    ),
    # A ball below an electromagnet; u = i^2 >= 0 (docs/derivations.md, "Magnetic levitation").
    PlantInfo(
        "magnetic_levitation",
        "smcjax.plants.magnetic_levitation:MagneticLevitation",
        {"m": 0.05, "c": 1e-4, "a": 0.0, "b": 0.0, "g": 9.81},
        ("x", "v"),
        2,
        (0.012, 0.0),
        -1.0,
        rules=dict.fromkeys(("m", "c", "g"), "positive")
        | dict.fromkeys(("a", "b"), "non-negative"),
        check_state=_levitation_gap,
    ),
    # Hauser-Sastry-Kokotovic's ball and beam, u = theta''; the law's model the approximate one
    # of relative degree 4 (docs/derivations.md, "Ball and beam").
    PlantInfo(
        "ball_and_beam",
        "smcjax.plants.ball_and_beam:BallAndBeam",
        {"B": 5.0 / 7.0, "g": 9.81, "g_min": 0.5},
        ("r", "v", "theta", "omega"),
        4,
        (0.2, 0.0, 0.0, 0.0),
        -1.0,
        rules=dict.fromkeys(("B", "g", "g_min"), "positive"),
        derivatives=MappingProxyType({"v": "r", "omega": "theta"}),
    ),
    # Cart and swinging load, force on the cart (docs/derivations.md, "Overhead crane").
    PlantInfo(
        "overhead_crane",
        "smcjax.plants.overhead_crane:OverheadCrane",
        {"M": 1.0, "m": 0.5, "l": 1.0, "g": 9.81},
        ("x", "v", "theta", "omega"),
        2,
        (0.0, 0.0, 0.0, 0.0),
        rules=dict.fromkeys(("M", "m", "l", "g"), "positive"),
        derivatives=MappingProxyType({"v": "x", "omega": "theta"}),
        subsystems=(("x", "v"), ("theta", "omega")),
    ),
)
"""The built-in plants (one entry each)."""


def _pid_derivative_gain(gains: dict, relative_degree: int) -> None:
    """A first-order plant has no measured e': the PID's derivative term must be off."""
    if relative_degree == 1 and gains["Kd"] != 0:
        raise ConfigError("pid on a plant of relative degree 1 needs Kd = 0")


def _gao_intervals(sample_time: float) -> dict:
    """Gao's reaching law s_(k+1) = (1 - q T) s_k - eps T sign(s_k) needs 0 < q T < 1
    (docs/derivations.md, "Discrete-time SMC")."""
    return {"q": (0.0, 1.0 / sample_time)}


# The switching term of a sign-type law (a term k sw(s) acting on u itself) discretised at
# the samples by explicit Euler (the law as written) or by implicit Euler of the set-valued
# sign (docs/derivations.md, "Implicit discretisation").
DISCRETISATIONS = ("explicit", "implicit")
_SIGN_TYPE = MappingProxyType({"discretisation": Setting("explicit", choices=DISCRETISATIONS)})


def _twisting_gains(gains: dict, relative_degree: int) -> None:
    """The twisting algorithm needs r1 > r2 (> 0 by ``positive_gains``): the larger gain on
    sign(e) is what makes the trajectory twist into the origin (docs/derivations.md)."""
    if not gains["r1"] > gains["r2"]:
        raise ConfigError(
            f"twisting needs r1 > r2 > 0, got r1 = {gains['r1']:g}, r2 = {gains['r2']:g}"
        )


_PID_GAINS = {"Kp": 105.0, "Ki": 4.0, "Kd": 0.8}
# Chapter 4's "Kp = 2, Ki = 125, K1 = 125, K2 = 95, eta = 5" (docs/derivations.md, "The laws").
_CHAPTER4_GAINS = {"Kp": 2.0, "Ki": 125.0, "k1": 125.0, "k2": 95.0, "eps1": 5.0, "eps2": 5.0}
CONTROLLERS: dict[str, ControllerInfo] = _table(
    ControllerInfo("none", "smcjax.control.none:NoControl", (), (), (1, 2)),
    # The thesis prints no PID gains: smcjax's choice for the pendulum (control/pid.py).
    ControllerInfo(
        "pid",
        "smcjax.control.pid:PID",
        ("Kp", "Ki", "Kd"),
        (),
        (1, 2),
        {"Kp": 60.0, "Ki": 10.0, "Kd": 6.0},
        check_gains=_pid_derivative_gain,
    ),
    ControllerInfo(
        "smc",
        "smcjax.control.smc:SMC",
        ("lam", "k", "eps"),
        ("lam",),
        default_gains={"lam": 10.0, "k": 35.0, "eps": 1.5},
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "pid_smc_eq",
        "smcjax.control.pid_smc_eq:PIDSMCEquivalent",
        ("Kp", "Ki", "Kd", "eps"),
        ("Kd",),
        default_gains={**_PID_GAINS, "eps": 1.0},
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "pid_smc",
        "smcjax.control.pid_smc:PIDSMC",
        ("Kp", "Ki", "Kd", "k", "ksc"),
        ("Kd",),
        default_gains={**_PID_GAINS, "k": 35.0, "ksc": 1.5},
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "pi_smc",
        "smcjax.control.pi_smc:PISMC",
        ("Kp", "Ki", "k", "ksc"),
        ("Kp",),
        (1,),
        {"Kp": 105.0, "Ki": 4.2, "k": 35.0, "ksc": 1.5},
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "pi_2smc",
        "smcjax.control.pi_2smc:PI2SMC",
        ("Kp", "Ki", "k1", "k2", "eps1", "eps2"),
        ("Kp",),
        default_gains=_CHAPTER4_GAINS,
    ),
    ControllerInfo(
        "pi_2smc_pd",
        "smcjax.control.pi_2smc_pd:PI2SMCWithPD",
        ("Kp", "Ki", "k1", "k2", "eps1", "eps2", "c"),
        ("Kp",),
        default_gains={**_CHAPTER4_GAINS, "c": 25.0},
        settings=MappingProxyType({"blend": Setting(0.5, 0.0, 1.0)}),
    ),
    # Beyond the thesis (docs/derivations.md, "Beyond the thesis").
    ControllerInfo(
        "super_twisting",
        "smcjax.control.super_twisting:SuperTwisting",
        ("lam", "k1", "k2"),
        ("lam",),
        switching="sign",
    ),
    ControllerInfo(
        "terminal",
        "smcjax.control.terminal:Terminal",
        ("beta", "gamma", "k", "eps"),
        ("beta",),
        gain_intervals=MappingProxyType({"gamma": (1.0, 2.0)}),
        settings=_SIGN_TYPE,
    ),
    # Adaptive gains that rise and fall, convergence-time laws, integral and discrete-time
    # SMC (docs/derivations.md, "Adaptive, convergence-time, integral and discrete SMC").
    ControllerInfo(
        "adaptive_smc",
        "smcjax.control.adaptive_smc:AdaptiveSMC",
        ("lam", "kbar", "eps", "mu"),
        ("lam", "kbar", "eps", "mu"),
        switching="sign",
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "adaptive_super_twisting",
        "smcjax.control.adaptive_super_twisting:AdaptiveSuperTwisting",
        ("lam", "omega", "eps", "mu", "alpha_m"),
        ("lam", "omega", "eps", "mu", "alpha_m"),
        switching="sign",
    ),
    ControllerInfo(
        "fixed_time",
        "smcjax.control.fixed_time:FixedTime",
        ("lam", "k1", "k2", "p", "q"),
        ("lam", "k1", "k2"),
        gain_intervals=MappingProxyType({"p": (0.0, 1.0), "q": (1.0, math.inf)}),
        switching="sign",
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "predefined_time",
        "smcjax.control.predefined_time:PredefinedTime",
        ("lam", "Tc", "p"),
        ("lam", "Tc"),
        gain_intervals=MappingProxyType({"p": (0.0, 1.0)}),
        switching="sign",
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "fast_terminal",
        "smcjax.control.fast_terminal:FastTerminal",
        ("beta", "gamma", "c", "rho", "k", "eps"),
        ("beta",),
        gain_intervals=MappingProxyType({"gamma": (1.0, 2.0), "rho": (1.0, math.inf)}),
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "integral_smc",
        "smcjax.control.integral_smc:IntegralSMC",
        ("Kp", "Kd", "k"),
        ("Kp", "Kd"),
        settings=_SIGN_TYPE,
    ),
    ControllerInfo(
        "discrete_smc",
        "smcjax.control.discrete_smc:DiscreteSMC",
        ("lam", "q", "eps"),
        ("lam", "q", "eps"),
        switching="sign",
        settings=_SIGN_TYPE,
        sampled_gain_intervals=_gao_intervals,
    ),
    # Higher-order sliding modes on the output error (docs/derivations.md, "Higher-order
    # sliding modes"): twisting is the exact algorithm with sign; the quasi-continuous laws
    # have no switching function (theirs is not read).
    ControllerInfo(
        "twisting",
        "smcjax.control.twisting:Twisting",
        ("r1", "r2"),
        ("r1", "r2"),
        switching="sign",
        check_gains=_twisting_gains,
    ),
    ControllerInfo(
        "quasi_continuous", "smcjax.control.quasi_continuous:QuasiContinuous", ("k",), ("k",)
    ),
    ControllerInfo("hosm", "smcjax.control.hosm:HOSM", ("k", "lam"), ("k", "lam"), (1, 2, 3, 4)),
    # Two layers of surfaces on an underactuated plant's two subsystems (Wang et al. 2004).
    ControllerInfo(
        "hierarchical_smc",
        "smcjax.control.hierarchical_smc:HierarchicalSMC",
        ("c1", "c2", "a", "k", "eta"),
        ("c1", "c2", "a"),
        (2,),
        {"c1": 1.5, "c2": 0.5, "a": 1.2, "k": 2.0, "eta": 0.1},
        needs_subsystems=True,
    ),
)
"""The built-in controllers (one entry each)."""


@dataclasses.dataclass(frozen=True)
class EstimatorInfo:
    """What the schema knows of an estimator without importing it.

    Attributes
    ----------
    name : str
        The scenario name (``[estimator] kind``).
    target : str or type
        ``"module:attribute"`` of the class (built-ins), or the class.
    parameters : mapping of str to Setting
        Its numeric parameters with their defaults and closed intervals (Levant's L): set in
        ``[estimator]``, tuned as ``estimator.<name>`` in ``[tuning] bounds``.
    order : Setting, optional
        For an estimator of derivatives: how many it estimates per measured signal (an
        integer setting ``order``; Levant's 1 to 5).
    fills : str
        How it fills the state the law needs (:data:`FILLS`): ``"derivatives"``, each measured
        signal and its derivatives up to ``order`` along the plant's ``derivatives`` (a
        differentiator per signal); ``"output"``, the controlled output's chain y, ...,
        y^(r-1) from the plant's model, the other states measured (an extended state
        observer); ``"measured"``, every state measured (a disturbance observer).
    compensate : bool, optional
        Whether the estimator has a disturbance estimate the law may cancel
        (``[estimator] compensate``, False by default), None if it has none.
    """

    name: str
    target: Any
    parameters: Mapping = dataclasses.field(default_factory=dict)
    order: Setting | None = None
    fills: str = "derivatives"
    compensate: bool | None = None

    def load(self) -> type:
        """The estimator class (imports its module)."""
        return _resolve(self.target)


FILLS = ("derivatives", "output", "measured")
_BANDWIDTH = Setting(50.0, 1e-9, 1e9)
ESTIMATORS: dict[str, EstimatorInfo] = _table(
    EstimatorInfo(
        "levant",
        "smcjax.estimators.levant:Levant",
        MappingProxyType({"L": Setting(50.0, 1e-9, 1e15)}),
        order=Setting(2, 1, 5),
    ),
    EstimatorInfo(
        "high_gain",
        "smcjax.estimators.high_gain:HighGain",
        MappingProxyType({"omega": _BANDWIDTH}),
        order=Setting(1, 1, 4),
    ),
    EstimatorInfo(
        "eso",
        "smcjax.estimators.eso:ESO",
        MappingProxyType({"omega_o": Setting(40.0, 1e-9, 1e9)}),
        fills="output",
        compensate=False,
    ),
    EstimatorInfo(
        "dob",
        "smcjax.estimators.dob:DOB",
        MappingProxyType({"bandwidth": Setting(20.0, 1e-9, 1e9)}),
        fills="measured",
        compensate=False,
    ),
)
"""The built-in estimators (``[estimator] kind``; ``none`` is the law reading the sensor)."""

ENTRY_POINT_GROUPS = {
    "plant": "smcjax.plants",
    "controller": "smcjax.controllers",
    "estimator": "smcjax.estimators",
}
# The JAX side makes a user object's entry (it checks the object against its base class), so
# the registry names it, as it names the classes, and imports it only when a user object comes.
_ENTRY_MAKERS = {
    "plant": "smcjax.plants.base:plant_entry",
    "controller": "smcjax.control.base:controller_entry",
    "estimator": "smcjax.estimators.base:estimator_entry",
}
_USER: dict[str, dict[str, Any]] = {"plant": {}, "controller": {}, "estimator": {}}
_TABLES = {"plant": PLANTS, "controller": CONTROLLERS, "estimator": ESTIMATORS}
_RESOLVED: dict[tuple, Any] = {}


def _resolve(target):
    if not isinstance(target, str):
        return target
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _user_entry(kind: str, obj, where: str, name: str | None):
    return _resolve(_ENTRY_MAKERS[kind])(obj, where, name)


def register_plant(plant) -> PlantInfo:
    """Make ``plant`` (an :class:`smcjax.plants.AbstractPlant` instance or subclass) available
    by its ``name`` in scenarios. Returns its registry entry."""
    info = _user_entry("plant", plant, cut(repr(plant)), None)
    _USER["plant"][info.name] = info
    return info


def register_controller(controller) -> ControllerInfo:
    """Make ``controller`` (an :class:`smcjax.control.AbstractController` subclass) available
    by its ``name`` in scenarios. Returns its registry entry."""
    info = _user_entry("controller", controller, cut(repr(controller)), None)
    _USER["controller"][info.name] = info
    return info


def register_estimator(estimator) -> EstimatorInfo:
    """Make ``estimator`` (an :class:`smcjax.estimators.AbstractEstimator` subclass)
    available by its ``name`` as ``[estimator] kind``. Returns its registry entry."""
    info = _user_entry("estimator", estimator, cut(repr(estimator)), None)
    _USER["estimator"][info.name] = info
    return info


def estimator_info(name, *, base: str | Path | None = None) -> EstimatorInfo:
    """The entry for an estimator kind (as :func:`plant_info`)."""
    return _lookup("estimator", name, base)


def plant_info(name, *, base: str | Path | None = None) -> PlantInfo:
    """The entry for a plant name, a registered name, an entry point or ``module:attribute``
    (the module looked up in folder ``base`` first, then on ``sys.path``)."""
    return _lookup("plant", name, base)


def controller_info(name, *, base: str | Path | None = None) -> ControllerInfo:
    """The entry for a controller name (as :func:`plant_info`)."""
    return _lookup("controller", name, base)


def _lookup(kind: str, name, base):
    key_name = "kind" if kind == "estimator" else "name"
    if not isinstance(name, str):
        raise ConfigError(f"[{kind}] {key_name} must be a string, got {quoted(name)}")
    table = _TABLES[kind]
    if name in table:
        return table[name]
    if name in _USER[kind]:
        return _USER[kind][name]
    if ":" in name:
        # Loaded and checked once per name and folder: the schema asks for the entry often.
        key = (kind, name, None if base is None else str(base))
        if key not in _RESOLVED:
            _RESOLVED[key] = _user_entry(kind, load_attribute(name, base), name, name)
        return _RESOLVED[key]
    for entry in importlib.metadata.entry_points(group=ENTRY_POINT_GROUPS[kind], name=name):
        obj = call_user_code(entry.load, name)
        info = _user_entry(kind, obj, name, name)
        _USER[kind][name] = info
        return info
    none = ("none",) if kind == "estimator" else ()
    valid = ", ".join(quoted(n)[1:-1] for n in (*none, *table, *_USER[kind]))
    raise ConfigError(f"unknown {kind} {quoted(name)}; valid: {valid} (or 'module:attribute')")
