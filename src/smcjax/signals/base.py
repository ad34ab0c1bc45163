"""Abstract signal types."""

import abc

import equinox as eqx
from jaxtyping import Array, Float


class AbstractReference(eqx.Module):
    """A reference y_d(t) that knows its first two time derivatives.

    The sliding-mode laws need y_d, y_d' and y_d'' (3.8)-(3.9); giving them analytically keeps
    the reaching-law identity exact instead of limited by numerical differentiation.
    """

    @abc.abstractmethod
    def __call__(self, t: Float[Array, ""]) -> tuple[Array, Array, Array]:
        """Return ``(y_d, y_d', y_d'')`` at time ``t``."""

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
