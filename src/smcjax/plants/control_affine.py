"""A user's plant from its control-affine terms: y^(r) = F(x, p) + G(x, p) u (3.4)."""

import math
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .._spec.errors import ConfigError
from .._spec.text import cut
from .._spec.user_code import call_user_code
from .base import RELATIVE_DEGREES, AbstractNormalFormPlant


class PreparedParams(NamedTuple):
    """A :class:`ControlAffine` plant's parameters and its ``prepare`` of them."""

    params: NamedTuple
    coefficients: object


class ControlAffine(AbstractNormalFormPlant):
    """A plant given by ``affine_terms(x, p) -> (F, G)`` with y^(r) = F + G u (3.4).

    Parameters
    ----------
    affine_terms : callable
        ``(x, p) -> (F, G)``, two scalars, traceable by JAX.
    name : str
        The plant's name (scenario files name it ``"module:attribute"``).
    states : sequence of str
        Names of the state components (the CSV columns).
    params : NamedTuple
        The parameters with their default values; a scenario's ``[plant] params`` overrides
        its fields, ``[plant] scale`` multiplies them and ``[robust] vary`` varies them.
    x0 : sequence of float
        The default initial state.
    relative_degree : int, optional
        1 to 4. Default: ``len(states)``, the normal form x = (y, y', ..., y^(r-1)).
    dynamics : callable, optional
        ``(t, x, u, p) -> x'`` for a state that is not the normal form. By default the
        dynamics follow from F and G: x_i' = x_(i+1), x_r' = F + G u. The disturbance d is
        added to y^(r) = the last component of x' (normal form) or to the component of index
        ``relative_degree - 1`` of x' (given dynamics, whose first r states are the output's
        chain y = x[0], y' = x[1], ..., y^(r-1) = x[r-1]).
    g_min : float, optional
        Enables the singularity regularisation: where |G| < g_min the law divides by g_min
        with G's sign, and such steps are counted as near-singular.
    prepare : callable, optional
        ``(p) -> c``: the terms of the parameters that F and G use (``b / J``, say), computed
        once per rollout before its loop; ``affine_terms`` and ``dynamics`` then receive
        ``c`` in place of ``p``. Arithmetic on the parameters inside ``affine_terms`` runs at
        every step, and XLA:CPU compiles it into a slower loop (docs/extending.md); ``c`` is
        any pytree of arrays (a NamedTuple, say).
    input_bounds : (float, float) or callable, optional
        The physical input range lo <= u <= hi before any controller limit, as two numbers
        (``(0.0, inf)`` for a magnetic levitation's current squared) or ``(p) -> (lo, hi)``
        of the parameters. Default unbounded.

    Notes
    -----
    The output is y = x[0] and its derivatives below the relative degree r are
    y^(i) = x[i], i < r. The input sign (for the PID baseline) is the sign of G at x0 under the
    default parameters.
    """

    affine_fn: Callable = eqx.field(static=True)
    name: str = eqx.field(static=True)
    state_names: tuple = eqx.field(static=True)
    defaults: NamedTuple = eqx.field(static=True)
    initial_state: tuple = eqx.field(static=True)
    relative_degree: int = eqx.field(static=True)
    dynamics_fn: Callable | None = eqx.field(static=True)
    g_min: float = eqx.field(static=True)
    input_sign: float = eqx.field(static=True)
    prepare_fn: Callable | None = eqx.field(static=True)
    bounds: tuple | Callable = eqx.field(static=True)

    def __init__(
        self,
        affine_terms: Callable,
        *,
        name: str,
        states,
        params: NamedTuple,
        x0,
        relative_degree: int | None = None,
        dynamics: Callable | None = None,
        g_min: float | None = None,
        prepare: Callable | None = None,
        input_bounds: tuple | Callable | None = None,
    ):
        where = f"plant {cut(repr(name))}"
        if not callable(affine_terms):
            raise ConfigError(f"{where}: affine_terms must be a function (x, p) -> (F, G)")
        if dynamics is not None and not callable(dynamics):
            raise ConfigError(f"{where}: dynamics must be a function (t, x, u, p) -> x'")
        if prepare is not None and not callable(prepare):
            raise ConfigError(f"{where}: prepare must be a function (p) -> coefficients")
        states = tuple(states)
        if not states or not all(isinstance(s, str) for s in states):
            raise ConfigError(f"{where}: states must be a non-empty sequence of names")
        if not (isinstance(params, tuple) and hasattr(params, "_fields")):
            raise ConfigError(f"{where}: params must be a NamedTuple of default values")
        x0 = tuple(float(v) for v in x0)
        if len(x0) != len(states):
            raise ConfigError(f"{where}: x0 has {len(x0)} values for {len(states)} states")
        degree = len(states) if relative_degree is None else relative_degree
        if degree not in RELATIVE_DEGREES or degree > len(states):
            raise ConfigError(
                f"{where}: relative degree {degree} with {len(states)} states; smcjax's laws "
                f"need one of {', '.join(map(str, RELATIVE_DEGREES))}, at most the number of "
                "states (give relative_degree and dynamics for a state beyond the normal form)"
            )
        if dynamics is None and degree != len(states):
            raise ConfigError(
                f"{where}: {len(states)} states with relative degree {degree} is not the "
                "normal form (y, y', ...); give dynamics(t, x, u, p)"
            )
        if g_min is not None and not (math.isfinite(g_min) and g_min > 0):
            raise ConfigError(f"{where}: g_min must be a positive number, got {g_min!r}")
        self.affine_fn = affine_terms
        self.name = name
        self.state_names = states
        self.defaults = params
        self.initial_state = x0
        self.relative_degree = degree
        self.dynamics_fn = dynamics
        self.g_min = 0.0 if g_min is None else float(g_min)
        self.prepare_fn = prepare
        self.bounds = _input_bounds(input_bounds, where)
        _, G = call_user_code(self.affine_terms, f"{name}: affine_terms", jnp.asarray(x0), params)
        self.input_sign = -1.0 if float(jnp.ravel(jnp.asarray(G))[0]) < 0 else 1.0

    def default_params(self):
        return self.defaults

    def default_x0(self):
        return self.initial_state

    def prepare(self, params):
        if self.prepare_fn is None or isinstance(params, PreparedParams):
            return params
        return PreparedParams(params, self.prepare_fn(params))

    def _terms_of(self, params):
        """What ``affine_terms`` and ``dynamics`` receive: ``prepare(p)`` if given, else p."""
        if self.prepare_fn is None:
            return params
        if isinstance(params, PreparedParams):
            return params.coefficients
        return self.prepare_fn(params)

    def affine_terms(self, x, params):
        F, G = self.affine_fn(x, self._terms_of(params))
        return jnp.asarray(F, dtype=float), jnp.asarray(G, dtype=float)

    def dynamics(self, t, x, u, params, d=0.0):
        if self.dynamics_fn is None:
            return super().dynamics(t, x, u, params, d)
        rate = jnp.asarray(self.dynamics_fn(t, x, u, self._terms_of(params)), dtype=float)
        return rate.at[self.relative_degree - 1].add(d)

    def gain_floor(self, params):
        return jnp.asarray(self.g_min)

    def state_derivatives(self):
        if self.dynamics_fn is None:
            return None  # the normal form
        # Given dynamics: the first r states are the output's chain y, y', ..., y^(r-1).
        chain = self.state_names[: self.relative_degree]
        return dict(zip(chain[1:], chain[:-1], strict=False))

    def input_bounds(self, params):
        if callable(self.bounds):
            plain = params.params if isinstance(params, PreparedParams) else params
            lo, hi = self.bounds(plain)
        else:
            lo, hi = self.bounds
        return jnp.asarray(lo, dtype=float), jnp.asarray(hi, dtype=float)


def _input_bounds(bounds, where: str) -> tuple | Callable:
    """``(lo, hi)`` floats with lo < hi (NaN refused; infinities allowed), or the callable."""
    if bounds is None:
        return (-math.inf, math.inf)
    if callable(bounds):
        return bounds
    try:
        lo, hi = (float(v) for v in bounds)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{where}: input_bounds must be (lo, hi) numbers or a function (p) -> (lo, hi), "
            f"got {cut(repr(bounds))}"
        ) from None
    if not lo < hi:
        raise ConfigError(f"{where}: input_bounds needs lo < hi, got ({lo}, {hi})")
    return (lo, hi)
