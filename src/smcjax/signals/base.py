"""Abstract signal types."""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


class AbstractReference(eqx.Module):
    """A reference y_d(t) that knows its first two time derivatives.

    The sliding-mode laws need y_d, y_d' and y_d'' (3.8)-(3.9); giving them analytically keeps
    the reaching-law identity exact instead of limited by numerical differentiation. A law on
    a plant of relative degree r > 2 needs y_d up to y_d^(r) (:meth:`derivatives`).
    """

    @abc.abstractmethod
    def __call__(self, t: Float[Array, ""]) -> tuple[Array, Array, Array]:
        """Return ``(y_d, y_d', y_d'')`` at time ``t``."""

    def derivatives(self, t, order: int) -> tuple:
        """``(y_d, y_d', ..., y_d^(order))`` at time ``t``.

        The first three are :meth:`__call__`'s. The default differentiates y_d''(t) by
        forward-mode automatic differentiation for the higher ones (exact to rounding for a
        reference JAX can differentiate); the built-in references give them analytically.
        """
        values = tuple(self(t))[: order + 1]
        t = jnp.asarray(t, dtype=float)
        derivative = lambda tt: self(tt)[2]  # noqa: E731
        for _ in range(order - 2):
            derivative = _time_derivative(derivative)
            values += (derivative(t),)
        return values

    @abc.abstractmethod
    def settle_scale(self, y0: Float[Array, ""], t1: float) -> Array:
        """The size of the manoeuvre, used for the 10-90 % and 2 % bands of the metrics."""

    def final_value(self, t1: float) -> Array:
        """The value the step-response metrics measure against: y_d(t1)."""
        return self(t1)[0]


class AbstractDisturbance(eqx.Module):
    """An additive disturbance d(t) where (3.4) puts it: the output's highest derivative."""

    @abc.abstractmethod
    def __call__(self, t: Float[Array, ""]) -> Array:
        """Return d(t)."""


def _time_derivative(f):
    """t -> f'(t) of a scalar function of time, by one forward-mode product."""
    return lambda t: jax.jvp(f, (t,), (jnp.ones_like(t),))[1]
