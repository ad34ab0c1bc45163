"""A high-gain observer (Khalil) on a chain of r integrators, every pole at -omega/eps.

For a plant whose output y has relative degree r, y^(r) = phi(x, u), the observer of
y, y', ..., y^(r-1) is (docs/derivations.md, "Linear observers")

    z_i' = z_(i+1) + (alpha_(i+1) / eps^(i+1)) (y - z_0),   i = 0, ..., r - 2,
    z_(r-1)' = phi0 + (alpha_r / eps^r) (y - z_0),

with phi0 the controller's nominal model of y^(r) (0 when it has none) and the Hurwitz
polynomial s^r + alpha_1 s^(r-1) + ... + alpha_r = (s + omega)^r, alpha_i = C(r, i) omega^i:
every pole at -omega/eps. The sampled update is the exact zero-order hold of ``linear``.
"""

from .._spec.estimators import HighGainParams, check_relative_degree, high_gain_size
from .linear import Zoh, observer_rate, zoh, zoh_step


def high_gain_pole(params: HighGainParams):
    """p = omega/eps: every pole of the observer at -p."""
    return params.omega / params.eps


def high_gain_rate(z, y, params: HighGainParams, phi0=0.0):
    """z' of the high-gain observer; ``z`` has shape (r,), r the relative degree (1 to 5)."""
    r = high_gain_size(z)
    return observer_rate(z, y, phi0, high_gain_pole(params), r - 1)


def high_gain_zoh(params: HighGainParams, relative_degree: int, tau) -> Zoh:
    """The exact sampled form over ``tau`` (y and phi0 held): see :func:`linear.zoh`."""
    r = check_relative_degree(relative_degree)
    return zoh(r, high_gain_pole(params), tau, r - 1)


def high_gain_step(z, y, params: HighGainParams, tau, phi0=0.0):
    """z(k+1) from z(k), the sample y(k) and the model's phi0(k), both held over ``tau``."""
    return zoh_step(high_gain_zoh(params, high_gain_size(z), tau), z, y, phi0)
