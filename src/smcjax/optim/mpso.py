"""Modified PSO of the thesis, (2.33)-(2.35): schedules for inertia, cognitive and social terms.

The iteration number ``i`` (``t`` in (2.34)-(2.35)) is 0-based: the first move uses ``i = 0``
and a run of ``k_max`` iterations uses ``i = 0 .. k_max - 1``.
"""

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from .base import SwarmOptimiser


def _as_float(i: ArrayLike) -> jax.Array:
    return jnp.asarray(i, dtype=jnp.result_type(float))


def mpso_inertia(i: ArrayLike, k_max: int) -> jax.Array:
    """Inertia (2.33): ``w = 2 - (1 + 1 / (2 k_max))**i``, from 1 at ``i = 0`` to ~0.354 at
    ``i = k_max = 90``."""
    return 2.0 - (1.0 + 1.0 / (2.0 * k_max)) ** _as_float(i)


def mpso_cognitive(i: ArrayLike) -> jax.Array:
    """Cognitive coefficient (2.34): ``C1 = exp(-0.05 t)``, from 1 at ``t = 0``."""
    return jnp.exp(-0.05 * _as_float(i))


def mpso_social(i: ArrayLike) -> jax.Array:
    """Social coefficient (2.35): ``C2 = exp(0.05 t) / (1 + 0.05 exp(0.05 t))``.

    Rises from 1/1.05 ~ 0.952 at ``t = 0`` to ~16.4 at ``t = 90``; tends to 20.
    """
    growth = jnp.exp(0.05 * _as_float(i))
    return growth / (1.0 + 0.05 * growth)


class MPSO(SwarmOptimiser):
    """Modified PSO (2.33)-(2.35) as published.

    ``V <- w V + C1 (P - X) + C2 (G - X)``, ``X <- X + V``, with ``w``, ``C1``, ``C2`` from
    :func:`mpso_inertia`, :func:`mpso_cognitive`, :func:`mpso_social` at the 0-based iteration
    and ``k_max = num_iterations``. The printed update has no random factors
    (``random_factors=False``); the default, ``random_factors=True`` as for every swarm here
    and for :func:`smcjax.tune`, multiplies ``C1`` and ``C2`` by uniform ``r1, r2`` per
    particle and dimension as in (2.31) (docs/optimisers.md compares the two). The thesis
    setting is ``num_particles=50, num_subswarms=5, num_iterations=90``; ``G`` is then the
    subswarm best (see :class:`~smcjax.optim.base.SwarmOptimiser` for the regrouping rule).

    Stability
    ---------
    ``C2`` grows to ~16 by iteration 90, far outside the usual PSO stability region
    ``c1 + c2 < 2 (1 + w)``; with ``k_max = 90``, ``C1 + C2`` exceeds ``2 (1 + w)`` from
    iteration 29 on. Particles away from their attractor then overshoot it with growing
    amplitude and are held only by the velocity limit ``velocity_limit`` and the boundary
    handling ``boundary``, which are therefore part of the algorithm: the schedule is
    implemented as published and the limits are explicit parameters. In practice each
    particle ends in a limit cycle, hopping across its attractor by the velocity limit, so the
    resolution of the search is set by ``velocity_limit`` (see ``docs/optimisers.md``).
    """

    def coefficients(self, iteration: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``(w, C1, C2)`` of (2.33)-(2.35) at the 0-based ``iteration``."""
        return (
            mpso_inertia(iteration, self.num_iterations),
            mpso_cognitive(iteration),
            mpso_social(iteration),
        )
