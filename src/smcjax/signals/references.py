"""Reference signals: constant, step and sine."""

import jax.numpy as jnp

from .base import AbstractReference


def _held(values, order):
    """The derivatives of a piecewise-constant reference: y_d, then zeros up to order."""
    value, zero, _ = values
    return (value,) + (zero,) * order


class ConstantReference(AbstractReference):
    """y_d(t) = value."""

    value: float = 0.0

    def __call__(self, t):
        zero = jnp.zeros_like(jnp.asarray(t, dtype=float))
        return zero + self.value, zero, zero

    def derivatives(self, t, order):
        return _held(self(t), order)

    def settle_scale(self, y0, t1):
        return jnp.abs(self.value - y0)


class StepReference(AbstractReference):
    """y_d(t) = initial for t < time, final afterwards.

    The derivatives are zero everywhere (the jump itself is not differentiated: it enters the
    laws through the error e, as a set-point change does in a real loop).
    """

    initial: float = 0.0
    final: float = 1.0
    time: float = 0.0

    def __call__(self, t):
        t = jnp.asarray(t, dtype=float)
        zero = jnp.zeros_like(t)
        return jnp.where(t < self.time, self.initial, self.final) + zero, zero, zero

    def derivatives(self, t, order):
        return _held(self(t), order)

    def settle_scale(self, y0, t1):
        return jnp.abs(self.final - y0)


class SineReference(AbstractReference):
    """y_d(t) = offset + amplitude sin(omega t), e.g. the thesis's y_d = 0.1 sin t."""

    amplitude: float = 1.0
    omega: float = 1.0
    offset: float = 0.0

    def __call__(self, t):
        t = jnp.asarray(t, dtype=float)
        a, w = self.amplitude, self.omega
        return (
            self.offset + a * jnp.sin(w * t),
            a * w * jnp.cos(w * t),
            -a * w**2 * jnp.sin(w * t),
        )

    def derivatives(self, t, order):
        # y_d^(n) = a w^n sin(w t + n pi/2): the phases cycle through sin, cos, -sin, -cos.
        values = self(t)[: order + 1]
        t = jnp.asarray(t, dtype=float)
        a, w = self.amplitude, self.omega
        cycle = (jnp.sin, jnp.cos, lambda v: -jnp.sin(v), lambda v: -jnp.cos(v))
        return values + tuple(a * w**n * cycle[n % 4](w * t) for n in range(3, order + 1))

    def settle_scale(self, y0, t1):
        # For tracking, the 2 % band is taken relative to the reference's amplitude.
        return jnp.abs(jnp.asarray(self.amplitude, dtype=float))
