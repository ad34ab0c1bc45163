"""The Van der Pol oscillator of the thesis (2.47)."""

from typing import NamedTuple

import jax.numpy as jnp

from .base import AbstractPlant


class VanDerPolParams(NamedTuple):
    """(2.47): x1'' = -a x1 + mu (1 - x1^2) x1' + b u, with a = 2, mu = 3, b = 1 (unitless)."""

    a: float = 2.0
    mu: float = 3.0
    b: float = 1.0


class VanDerPol(AbstractPlant):
    """States ``x1`` (the output y) and ``x2`` = x1'. G = b never vanishes.

    Default x0 = (pi/60, 0), as in the thesis's Example 2.
    """

    name = "van_der_pol"
    state_names = ("x1", "x2")
    relative_degree = 2

    def default_params(self):
        return VanDerPolParams()

    def default_x0(self):
        return (float(jnp.pi / 60), 0.0)

    def dynamics(self, t, x, u, params, d=0.0):
        F, G = self.affine_terms(x, params)
        return jnp.stack([x[1], F + G * u + d])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def affine_terms(self, x, params):
        x1, x2 = x[0], x[1]
        F = -params.a * x1 + params.mu * (1.0 - x1**2) * x2
        return F, jnp.asarray(params.b, dtype=float) + 0.0 * x1
