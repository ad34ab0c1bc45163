"""The plant interface shared by every model.

A plant is a stateless :class:`equinox.Module`; its parameters are a separate pytree (a
NamedTuple of floats with the thesis's values as defaults), so that gains, parameters and
initial states can all be vmapped or differentiated independently. Callbacks follow the
python-control convention ``f(t, x, u, params)``.

Every plant is control-affine in its controlled output y: with r its relative degree,

    y^(r) = F(x, p) + G(x, p) u + d(t)                                    (3.4)

where d is the disturbance. The sliding-mode laws ask the plant for the input that produces
a desired y^(r) (:meth:`AbstractPlant.invert`); the plant decides how to stay finite where
G vanishes.
"""

import abc
from typing import ClassVar, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._spec.errors import ConfigError
from .._spec.registry import PLANTS, PlantInfo
from .._spec.text import cut, quoted
from .._spec.user_code import call_user_code

RELATIVE_DEGREES = (1, 2, 3, 4)
"""The relative degrees a plant may declare: those some law is written for (``hosm``)."""


class AbstractPlant(eqx.Module):
    """Abstract control-affine plant: the stable contract of a user's own plant.

    A subclass declares the four attributes below (as class attributes, or as static fields
    when they vary per instance, as :class:`smcjax.plants.ControlAffine`'s do) and implements
    the abstract methods (docs/extending.md). The other methods have documented defaults. A
    built-in plant names its registry entry instead (``class VanDerPol(AbstractPlant,
    entry="van_der_pol")``), which gives it the four attributes, ``default_params`` and
    ``default_x0``.

    Attributes
    ----------
    name : str
        The scenario name of the plant.
    state_names : tuple of str
        Names of the displayed state components, in order (the CSV columns).
    relative_degree : int
        Relative degree of the controlled output with respect to u (1 to 4; most laws need 1
        or 2, the higher-order sliding mode ``hosm`` any of them).
    input_sign : float
        Sign of G near the operating point; the PID baseline multiplies its output by it.
    output_names : tuple of str
        Class attribute, optional: the controlled outputs, one per channel, by the state each
        is (default: the first state); their relative degrees are ``relative_degrees``. The
        laws here are single-output: a plant of several outputs needs a multi-channel law.
    keep_stages : bool
        Class attribute, default False: keep each RK stage's rate once computed
        (``smcjax._sim.fusion.computed_once``) instead of letting XLA recompute it in the next
        stage and in the step's sum. Worth it for a plant whose rate is long to compute (the
        conical tank's cube root); for a short rate recomputing is cheaper. Measure with
        ``benchmarks/bench_scenarios.py``.
    """

    keep_stages: ClassVar[bool] = False
    # The controlled outputs, one per channel, by the state each is (SISO: one). A user's
    # plant whose output is not its first state names it.
    output_names: ClassVar[tuple[str, ...] | None] = None
    # An underactuated plant's two subsystems, (position, rate) state pairs, the output's
    # first; with them it gives subsystem_terms (what hierarchical_smc reads).
    subsystems: ClassVar[tuple | None] = None

    def __init_subclass__(cls, entry: str | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if entry is not None:
            info = PLANTS[entry]
            cls.name, cls.state_names, cls.relative_degree, cls.input_sign = (
                info.class_attributes()
            )
            cls.default_params = lambda self: info.default_params()
            cls.default_x0 = lambda self: info.x0
            cls.output_names = info.outputs
            cls.subsystems = info.subsystems

    name: eqx.AbstractVar[str]
    state_names: eqx.AbstractVar[tuple[str, ...]]
    relative_degree: eqx.AbstractVar[int]
    input_sign: eqx.AbstractVar[float]

    @abc.abstractmethod
    def default_params(self) -> NamedTuple:
        """The documented default parameters."""

    @abc.abstractmethod
    def default_x0(self) -> tuple[float, ...]:
        """The documented default initial state, in display coordinates."""

    @abc.abstractmethod
    def dynamics(self, t, x, u, params, d=0.0) -> Float[Array, " n"]:
        """The state derivative x' = f(x) + g(x) u, with d added to y^(r)."""

    @abc.abstractmethod
    def output(self, x, params) -> Float[Array, ""]:
        """The controlled output y."""

    def output_rate(self, x, params) -> Float[Array, ""]:
        """y' as a function of the state (plants of relative degree 2 or more)."""
        raise NotImplementedError(f"{self.name} has relative degree {self.relative_degree}")

    def output_derivatives(self, x, params) -> tuple:
        """``(y, y', ..., y^(r-1))`` as functions of the state, r the relative degree: what a
        law of order r reads (``smcjax.control.error_signals``).

        Default: :meth:`output` and, for r = 2, :meth:`output_rate`. A plant of relative
        degree 3 or 4 whose state is not the normal form overrides it.
        """
        if self.relative_degree == 1:
            return (self.output(x, params),)
        if self.relative_degree == 2:
            return self.output(x, params), self.output_rate(x, params)
        raise NotImplementedError(
            f"{self.name} has relative degree {self.relative_degree}: give output_derivatives"
        )

    @abc.abstractmethod
    def affine_terms(self, x, params) -> tuple[Array, Array]:
        """``(F, G)`` with y^(r) = F + G u (no disturbance)."""

    @abc.abstractmethod
    def gain_floor(self, params) -> Float[Array, ""]:
        """g_min: |G| below it is regularised by the law and counted as near-singular
        (0 for a plant whose G never vanishes)."""

    def invert(self, x, target, params) -> Float[Array, ""]:
        """The input u that makes y^(r) equal ``target`` under the model ``params``.

        Where |G| falls below the plant's :meth:`gain_floor` g_min the division uses g_min
        with G's sign, so the law stays bounded (and the step is counted as near-singular by
        the metrics).
        """
        F, G = self.affine_terms(x, params)
        return (target - F) / self.regularised_gain(G, params)

    def regularised_gain(self, G, params):
        """G, with |G| < g_min replaced by g_min with G's sign (unchanged when g_min = 0)."""
        g_min = self.gain_floor(params)
        small = jnp.abs(G) < g_min
        return jnp.where(small, jnp.where(G >= 0, g_min, -g_min), G)

    def singularity_threshold(self, params) -> Float[Array, ""]:
        """|G| below this counts as a near-singular step: the gain floor g_min."""
        return jnp.asarray(self.gain_floor(params), dtype=float)

    def model_params(self, params):
        """The parameters the controller's internal model uses (default: the true ones)."""
        return params

    def prepare(self, params):
        """``params`` with the coefficients derived from them, computed once per rollout.

        The rollout calls this on the true parameters and on a fixed model's before its
        loop and passes the result to every method in place of ``params`` (default: the
        parameters themselves). A plant whose terms share a function of its parameters (the
        tank's 3 H^2 / (pi R^2)) returns a NamedTuple of its fields and those coefficients,
        and its methods read them from it: written inside every method, with the parameters
        as data, the compiled loop computes the terms that use them apart instead of once
        (benchmarks/README.md). The methods must accept the plain parameters too (the bridge
        and the identification call them outside a rollout), and ``prepare`` of a prepared
        value returns it unchanged.
        """
        return params

    def observed_state(self, x, params, model):
        """The state as a controller with model parameters ``model`` knows it, when the true
        state is ``x`` under ``params``.

        The controller measures the display coordinates (the tank's level, the angles) and
        expresses them in its own model; by default the integrated state is what is measured,
        whatever the parameters.

        A model that follows the true parameters (``ClosedLoop.model`` None, the model
        ``model_params(params)``) knows the true state: the closed loop then takes ``x`` as
        it is without calling this, so ``observed_state(x, params, model_params(params))``
        must be ``x``.
        """
        return x

    def to_state(self, x_display, params) -> Float[Array, " n"]:
        """Display coordinates (the scenario's x0, the CSV) to integrated state."""
        return jnp.asarray(x_display, dtype=float)

    def to_display(self, x, params) -> Float[Array, " n"]:
        """Integrated state to display coordinates."""
        return x

    def input_bounds(self, params) -> tuple[Array, Array]:
        """Physical input range before any controller limit (default unbounded)."""
        return jnp.asarray(-jnp.inf), jnp.asarray(jnp.inf)

    @property
    def outputs(self) -> tuple[str, ...]:
        """The controlled outputs' state names (``output_names``; default the first state)."""
        return self.state_names[:1] if self.output_names is None else tuple(self.output_names)

    @property
    def relative_degrees(self) -> tuple[int, ...]:
        """The relative degree of each output channel (SISO: ``(relative_degree,)``)."""
        return (self.relative_degree,) * len(self.outputs)

    def subsystem_terms(self, x, params) -> tuple:
        """``((f1, b1), (f2, b2))`` of the two :attr:`subsystems`, z_i'' = f_i + b_i u, for a
        plant that declares them (``smcjax.plants.OverheadCrane``)."""
        raise NotImplementedError(f"{self.name} declares no subsystems")

    def state_derivatives(self) -> dict | None:
        """State name -> the state it is the time derivative of (display coordinates), for
        the estimators that fill an unmeasured state from a measured one; None for the
        normal form x = (y, y', ...). Default: none known (a state layout of your own:
        override it, e.g. ``{"omega": "theta"}``)."""
        return {}


class AbstractNormalFormPlant(AbstractPlant):
    """A plant whose state is its output and the output's derivatives, x = (y, y', ...,
    y^(r-1)), r = ``relative_degree`` = the number of states: the dynamics follow from the
    affine terms, x_i' = x_(i+1) and x_r' = F + G u + d.

    A subclass implements :meth:`affine_terms` and :meth:`gain_floor` (and the four attributes
    and two defaults, or names its registry entry).
    """

    def dynamics(self, t, x, u, params, d=0.0):
        F, G = self.affine_terms(x, params)
        return jnp.stack([*(x[i] for i in range(1, x.shape[0])), F + G * u + d])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def output_derivatives(self, x, params):
        return tuple(x[i] for i in range(self.relative_degree))

    def state_derivatives(self):
        return None


def check_plant(plant: AbstractPlant, params, x0, where: str) -> None:
    """A user plant evaluated once at x0 under its default parameters: ``affine_terms`` gives
    two finite scalars, ``dynamics`` a finite vector of one entry per state, and both can be
    traced by JAX (a Python ``if`` on the state is refused here, not deep inside a rollout);
    for relative degree r > 2, ``output_derivatives`` r finite scalars."""
    n = len(plant.state_names)
    if len(x0) != n:
        raise ConfigError(f"{where}: default_x0 has {len(x0)} values for {n} states")
    if plant.relative_degree not in RELATIVE_DEGREES:
        raise ConfigError(
            f"{where}: relative degree {plant.relative_degree!r}; smcjax needs one of "
            f"{', '.join(map(str, RELATIVE_DEGREES))}"
        )
    x = call_user_code(plant.to_state, f"{where}: to_state", jnp.asarray(x0, dtype=float), params)
    terms = call_user_code(plant.affine_terms, f"{where}: affine_terms", x, params)
    if not (isinstance(terms, tuple) and len(terms) == 2):
        raise ConfigError(f"{where}: affine_terms must return (F, G), got {cut(repr(terms))}")
    for label, value in zip(("F", "G"), terms, strict=True):
        shape = jnp.shape(value)
        if shape != ():
            raise ConfigError(
                f"{where}: affine_terms must return two scalars; {label} has shape {shape}"
            )
        if not np.isfinite(float(value)):
            raise ConfigError(
                f"{where}: affine_terms at x0 = {tuple(x0)} gives {label} = {float(value)}, "
                "not finite"
            )
    if plant.relative_degree > 2:
        _check_output_derivatives(plant, x, params, x0, where)
    rate = call_user_code(plant.dynamics, f"{where}: dynamics", 0.0, x, 0.0, params)
    if jnp.shape(rate) != (n,):
        raise ConfigError(
            f"{where}: dynamics must return one rate per state, shape ({n},); got "
            f"{jnp.shape(rate)}"
        )
    if not np.all(np.isfinite(np.asarray(rate))):
        raise ConfigError(f"{where}: dynamics at x0 = {tuple(x0)} is not finite")
    # The rollout traces both: do it once now, so untraceable code is one line naming it.
    call_user_code(jax.eval_shape, f"{where}: affine_terms", plant.affine_terms, x, params)
    call_user_code(jax.eval_shape, f"{where}: dynamics", plant.dynamics, 0.0, x, 0.0, params)


def _check_output_derivatives(plant: AbstractPlant, x, params, x0, where: str) -> None:
    """``output_derivatives`` at x0: r finite scalars, traceable."""
    label = f"{where}: output_derivatives"
    r = plant.relative_degree
    chain = call_user_code(plant.output_derivatives, label, x, params)
    if not (isinstance(chain, tuple | list) and len(chain) == r):
        raise ConfigError(f"{label} must return (y, ..., y^({r - 1})), {r} scalars")
    for i, value in enumerate(chain):
        if jnp.shape(value) != () or not np.isfinite(float(value)):
            raise ConfigError(
                f"{label} at x0 = {tuple(x0)}: y^({i}) is {cut(repr(value))}, not a finite scalar"
            )
    call_user_code(jax.eval_shape, label, plant.output_derivatives, x, params)


def plant_entry(obj, where: str, name: str | None = None) -> PlantInfo:
    """The registry entry of a user's plant ``obj`` (an :class:`AbstractPlant` instance or
    subclass); ``name`` is its scenario name (default: ``plant.name``)."""
    if isinstance(obj, type) and issubclass(obj, AbstractPlant):
        plant = call_user_code(obj, where)
    elif isinstance(obj, AbstractPlant):
        plant = obj
    else:
        raise ConfigError(
            f"{quoted(where)} is {quoted(type(obj).__name__)}, not an smcjax.plants.AbstractPlant "
            "instance or subclass"
        )
    params = call_user_code(plant.default_params, where)
    x0 = tuple(float(v) for v in call_user_code(plant.default_x0, where))
    check_plant(plant, params, x0, where)
    derivatives = call_user_code(plant.state_derivatives, f"{where}: state_derivatives")
    states = tuple(plant.state_names)
    if derivatives is not None and not (
        isinstance(derivatives, dict)
        and set(derivatives) <= set(states)
        and set(derivatives.values()) <= set(states)
    ):
        raise ConfigError(
            f"{where}: state_derivatives must map state names to state names "
            f"({', '.join(states)}), got {cut(repr(derivatives))}"
        )
    outputs = call_user_code(lambda: plant.outputs, f"{where}: output_names")
    if not (outputs and set(outputs) <= set(states)):
        raise ConfigError(
            f"{where}: output_names must name states of {', '.join(states)}, got "
            f"{cut(repr(outputs))}"
        )
    return PlantInfo(
        name=plant.name if name is None else name,
        target=plant,
        params=type(params),
        states=tuple(plant.state_names),
        relative_degree=int(plant.relative_degree),
        x0=x0,
        input_sign=float(plant.input_sign),
        defaults=params,
        derivatives=derivatives,
        outputs=tuple(outputs),
        subsystems=_user_subsystems(plant, states, where),
    )


def _user_subsystems(plant: AbstractPlant, states: tuple, where: str):
    """A user plant's ``subsystems``: None, or two (position, rate) pairs of its states."""
    subsystems = plant.subsystems
    if subsystems is None:
        return None
    pairs = tuple(tuple(pair) for pair in subsystems)
    if not (len(pairs) == 2 and all(len(p) == 2 and set(p) <= set(states) for p in pairs)):
        raise ConfigError(
            f"{where}: subsystems must be two (position, rate) pairs of its states "
            f"({', '.join(states)}), got {cut(repr(subsystems))}"
        )
    return pairs
