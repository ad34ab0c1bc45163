"""The Van der Pol oscillator of the thesis (2.47)."""

import jax.numpy as jnp

from .._spec.parameters import VanDerPolParams as VanDerPolParams
from .base import AbstractNormalFormPlant


class VanDerPol(AbstractNormalFormPlant, entry="van_der_pol"):
    """States ``x1`` (the output y) and ``x2`` = x1'. G = b never vanishes.

    Default x0 = (pi/60, 0), as in the thesis's Example 2.
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = b never vanishes

    def affine_terms(self, x, params):
        x1, x2 = x[0], x[1]
        F = -params.a * x1 + params.mu * (1.0 - x1**2) * x2
        return F, jnp.asarray(params.b, dtype=float) + 0.0 * x1
