"""The Van der Pol oscillator of the thesis (2.47)."""

import jax.numpy as jnp

from .._spec.parameters import VanDerPolParams as VanDerPolParams
from .._spec.registry import PLANTS
from .base import AbstractPlant


class VanDerPol(AbstractPlant):
    """States ``x1`` (the output y) and ``x2`` = x1'. G = b never vanishes.

    Default x0 = (pi/60, 0), as in the thesis's Example 2.
    """

    name, state_names, relative_degree, input_sign = PLANTS["van_der_pol"].class_attributes()

    def default_params(self):
        return VanDerPolParams()

    def default_x0(self):
        return PLANTS["van_der_pol"].x0

    def dynamics(self, t, x, u, params, d=0.0):
        F, G = self.affine_terms(x, params)
        return jnp.stack([x[1], F + G * u + d])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = b never vanishes

    def affine_terms(self, x, params):
        x1, x2 = x[0], x[1]
        F = -params.a * x1 + params.mu * (1.0 - x1**2) * x2
        return F, jnp.asarray(params.b, dtype=float) + 0.0 * x1
