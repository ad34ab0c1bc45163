"""Higher-order sliding-mode laws on the output error: the twisting algorithm and Levant's
quasi-continuous controllers (docs/derivations.md, "Higher-order sliding modes").

Each returns sigma^(r)*, the r-th derivative of the sliding variable sigma the law prescribes
from sigma, sigma', ..., sigma^(r-1); the controllers impose it on the model and invert the
plant for it, as every law does.
"""

import jax.numpy as jnp

QUASI_CONTINUOUS_BETAS = {1: (), 2: (1.0,), 3: (1.0, 2.0), 4: (0.5, 1.0, 3.0)}
"""Levant's coefficients beta_1, ..., beta_(r-1) of the quasi-continuous r-sliding controller
for r = 1 to 4 (Levant 2005, "Quasi-continuous high-order sliding-mode controllers", IEEE
TAC 50(11)), tuned there so that the controller converges for a large enough gain."""


def twisting(sw_sigma, sw_rate, r1, r2):
    """sigma''* = -r1 sw(sigma) - r2 sw(sigma'): the twisting algorithm (Levant 1993),
    r1 > r2 > 0."""
    return -r1 * sw_sigma - r2 * sw_rate


def _power(a, p):
    """a^p for a >= 0 and 0 < p < 1, 0 at a = 0 with a finite gradient there (a where on both
    sides of the power, as ``smcjax.sliding.reaching``'s |s|^alpha)."""
    positive = a > 0.0
    safe = jnp.where(positive, a, 1.0)
    return jnp.where(positive, jnp.sqrt(safe) if p == 0.5 else safe**p, 0.0)


def quasi_continuous_ratio(sigma: tuple, betas: tuple | None = None):
    """Levant's Psi_(r-1,r)(sigma, sigma', ..., sigma^(r-1)), in [-1, 1].

    With phi_0 = sigma, N_0 = |sigma|, Psi_0 = sign(sigma) and, for i = 1, ..., r-1,

        phi_i = sigma^(i) + beta_i N_(i-1)^((r-i)/(r-i+1)) Psi_(i-1),
        N_i   = |sigma^(i)| + beta_i N_(i-1)^((r-i)/(r-i+1)),      Psi_i = phi_i / N_i,

    |phi_i| <= N_i, so |Psi_i| <= 1. Psi is continuous except where N_(r-1) = 0, i.e. on the
    r-sliding set sigma = sigma' = ... = sigma^(r-1) = 0, where it is set to 0. ``betas``
    defaults to :data:`QUASI_CONTINUOUS_BETAS` for r = ``len(sigma)``.
    """
    r = len(sigma)
    betas = QUASI_CONTINUOUS_BETAS[r] if betas is None else betas
    size = jnp.abs(sigma[0])
    ratio = jnp.sign(sigma[0])
    for i in range(1, r):
        term = betas[i - 1] * _power(size, (r - i) / (r - i + 1))
        size = jnp.abs(sigma[i]) + term
        positive = size > 0.0
        ratio = jnp.where(
            positive, (sigma[i] + term * ratio) / jnp.where(positive, size, 1.0), 0.0
        )
    return ratio


def quasi_continuous(sigma: tuple, k, betas: tuple | None = None):
    """sigma^(r)* = -k Psi_(r-1,r)(sigma, ..., sigma^(r-1)): Levant's quasi-continuous
    r-sliding controller (:func:`quasi_continuous_ratio`), k > 0."""
    return -k * quasi_continuous_ratio(sigma, betas)
