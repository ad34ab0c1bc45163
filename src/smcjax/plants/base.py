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
import jax.numpy as jnp
from jaxtyping import Array, Float


class AbstractPlant(eqx.Module):
    """Abstract control-affine plant: the stable contract of a user's own plant.

    A subclass declares the four attributes below (as class attributes, or as static fields
    when they vary per instance, as :class:`smcjax.plants.ControlAffine`'s do) and implements
    the abstract methods (docs/extending.md). The other methods have documented defaults.

    Attributes
    ----------
    name : str
        The scenario name of the plant.
    state_names : tuple of str
        Names of the displayed state components, in order (the CSV columns).
    relative_degree : int
        Relative degree of the controlled output with respect to u (1 or 2).
    input_sign : float
        Sign of G near the operating point; the PID baseline multiplies its output by it.
    keep_stages : bool
        Class attribute, default False: keep each RK stage's rate once computed
        (``smcjax._sim.fusion.computed_once``) instead of letting XLA recompute it in the next
        stage and in the step's sum. Worth it for a plant whose rate is long to compute (the
        conical tank's cube root: 1.4 times faster); for short rates recomputing is cheaper
        (the DC motor example: 1.3 times slower kept). Measure with
        ``benchmarks/bench_scenarios.py``.
    """

    keep_stages: ClassVar[bool] = False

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
        """y' as a function of the state (plants of relative degree 2 only)."""
        raise NotImplementedError(f"{self.name} has relative degree {self.relative_degree}")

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
        and its methods read them from it. Written inside every method, with the
        parameters as data, the compiled loop computed the terms that use it apart instead
        of once (the tank's level: nine cube roots per step instead of four, 1.8 times the
        time of the same loop with its parameters as constants). The methods
        must accept the plain parameters too (the bridge and the identification call them
        outside a rollout), and ``prepare`` of a prepared value returns it unchanged.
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
