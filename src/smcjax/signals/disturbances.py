"""Disturbances d(t): none, constant, sine, pulse and sums of these."""

import jax.numpy as jnp

from .base import AbstractDisturbance


class NoDisturbance(AbstractDisturbance):
    """d(t) = 0."""

    def __call__(self, t):
        return jnp.zeros_like(jnp.asarray(t, dtype=float))


class ConstantDisturbance(AbstractDisturbance):
    """d(t) = value."""

    value: float = 0.0

    def __call__(self, t):
        return jnp.zeros_like(jnp.asarray(t, dtype=float)) + self.value


class SineDisturbance(AbstractDisturbance):
    """d(t) = amplitude sin(omega t): the thesis's d = 10 sin t and the 0.5 sin t uncertainty."""

    amplitude: float = 1.0
    omega: float = 1.0

    def __call__(self, t):
        return self.amplitude * jnp.sin(self.omega * jnp.asarray(t, dtype=float))


class PulseDisturbance(AbstractDisturbance):
    """A rectangular pulse of the given area on [start, start + width).

    This is how smcjax reads the thesis's impulse d = 1000 delta(10 t): an impulse of stated
    area, start and width, so that its effect does not depend on the step size
    (docs/derivations.md, "Disturbances").
    """

    area: float = 1.0
    start: float = 0.0
    width: float = 0.01

    def __call__(self, t):
        t = jnp.asarray(t, dtype=float)
        inside = (t >= self.start) & (t < self.start + self.width)
        return jnp.where(inside, self.area / self.width, 0.0)


class SumDisturbance(AbstractDisturbance):
    """The sum of several disturbances, e.g. d = 10 sin t plus the 0.5 sin t uncertainty."""

    terms: tuple[AbstractDisturbance, ...]

    def __call__(self, t):
        total = jnp.zeros_like(jnp.asarray(t, dtype=float))
        for term in self.terms:
            total = total + term(t)
        return total
