"""The double integrator m y'' = u + m d: the simplest plant of relative degree 2, and the
example of a built-in plant that is one file and one registry entry (docs/extending.md)."""

import jax.numpy as jnp

from .base import AbstractNormalFormPlant


class DoubleIntegrator(AbstractNormalFormPlant, entry="double_integrator"):
    """States ``y`` and ``v`` = y'; y'' = u / m + d, so F = 0 and G = 1/m (never zero).

    Parameters (registry entry): ``m`` > 0, the mass [kg] (1). Default x0 = (1, 0).
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = 1/m never vanishes

    def affine_terms(self, x, params):
        return jnp.zeros_like(x[0]), 1.0 / params.m + 0.0 * x[0]
