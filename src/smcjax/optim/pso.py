"""Standard particle swarm optimisation, thesis (2.31)-(2.32), with linearly decreasing inertia."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._spec.errors import ConfigError
from .base import SwarmOptimiser


def linear_inertia(i: ArrayLike, k_max: int, w_start: float, w_end: float) -> jax.Array:
    """Inertia decreasing linearly from ``w_start`` at ``i = 0`` to ``w_end`` at ``i = k_max``.

    ``w = w_start + (w_end - w_start) i / k_max`` (Shi and Eberhart); ``i`` is the 0-based
    iteration number. ``w_start == w_end`` gives a constant inertia.
    """
    fraction = jnp.asarray(i, dtype=jnp.result_type(float)) / k_max
    return w_start + (w_end - w_start) * fraction


class PSO(SwarmOptimiser):
    """Standard PSO (2.31)-(2.32): random factors ``r1, r2`` and fixed ``c1, c2``.

    ``V <- w^k V + c1 r1 (Pb_i - X_i) + c2 r2 (Gb - X_i)``, ``X <- X + V``, with ``w^k`` from
    :func:`linear_inertia` (default 0.9 -> 0.4 over ``num_iterations``) and
    ``c1 = c2 = 1.49445``. With ``num_subswarms > 1`` the social attractor ``Gb`` is the
    subswarm best. Shared parameters and the iteration are described in
    :class:`~smcjax.optim.base.SwarmOptimiser`.

    Parameters
    ----------
    cognitive, social : float
        ``c1`` and ``c2``.
    inertia_start, inertia_end : float
        ``w`` at iteration 0 and at iteration ``num_iterations``; equal values give a constant
        inertia.
    """

    cognitive: float = eqx.field(static=True, default=1.49445)
    social: float = eqx.field(static=True, default=1.49445)
    inertia_start: float = eqx.field(static=True, default=0.9)
    inertia_end: float = eqx.field(static=True, default=0.4)

    def __check_init__(self) -> None:
        values = (self.cognitive, self.social, self.inertia_start, self.inertia_end)
        if not all(np.isfinite(value) for value in values):
            raise ConfigError("PSO: cognitive, social and inertia coefficients must be finite")

    def coefficients(self, iteration: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``(w^k, c1, c2)`` of (2.31) at the 0-based ``iteration``."""
        inertia = linear_inertia(
            iteration, self.num_iterations, self.inertia_start, self.inertia_end
        )
        return inertia, jnp.asarray(self.cognitive), jnp.asarray(self.social)
