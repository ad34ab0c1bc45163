"""The linear extended state observer (Gao 2003), bandwidth-parameterised.

For a plant y^(r) = f + b0 u, f the total disturbance (everything but the nominal input
gain b0), the r + 1 states z_0, ..., z_(r-1), z_r estimate y, ..., y^(r-1) and f
(docs/derivations.md, "Linear observers"):

    z_i' = z_(i+1) + beta_(i+1) (y - z_0),          i = 0, ..., r - 2,
    z_(r-1)' = z_r + b0 u + beta_r (y - z_0),
    z_r' = beta_(r+1) (y - z_0),

beta_i = C(r + 1, i) omega_o^i (Gao 2003, "Scaling and bandwidth-parameterization based
controller tuning", ACC: every pole at -omega_o). A law may cancel the estimate z_r of f
(:func:`eso_disturbance`). The sampled update is the exact zero-order hold of ``linear``.
"""

import jax.numpy as jnp

from .._spec.estimators import EsoParams, check_relative_degree, eso_size
from .linear import Zoh, observer_rate, zoh, zoh_step


def eso_rate(z, y, u, params: EsoParams):
    """z' of the ESO; ``z`` has shape (r + 1,), r the relative degree (1 to 5)."""
    r = eso_size(z)
    return observer_rate(z, y, params.b0 * u, params.omega_o, r - 1)


def eso_zoh(params: EsoParams, relative_degree: int, tau) -> Zoh:
    """The exact sampled form over ``tau`` (y and u held; b0 folded into ``gamma_w``)."""
    r = check_relative_degree(relative_degree)
    return zoh(r + 1, params.omega_o, tau, r - 1, params.b0)


def eso_step(z, y, u, params: EsoParams, tau):
    """z(k+1) from z(k), the sample y(k) and the input u(k), both held over ``tau``."""
    return zoh_step(eso_zoh(params, eso_size(z), tau), z, y, u)


def eso_disturbance(z):
    """The estimate of the total disturbance f: the last state."""
    return jnp.asarray(z)[-1]
