"""Sliding surfaces in the error e = y_d - y (3.5), e' its rate and I = int_0^t e."""

import jax.numpy as jnp


def linear_surface(e, de, lam):
    """s = e' + lambda e, the n = 2 case of (2.6)-(2.7)."""
    return de + lam * e


def pid_surface(e, de, integral, Kp, Ki, Kd):
    """s = Kp e + Kd e' + Ki int e (3.6)."""
    return Kp * e + Kd * de + Ki * integral


def pi_surface(e, integral, Kp, Ki):
    """s = Kp e + Ki int e (4.1)."""
    return Kp * e + Ki * integral


def pd_surface(e, de, Kp, Kd=1.0):
    """s = Kp e + Kd e' (4.7 with Kd = 1 in the thesis)."""
    return Kp * e + Kd * de


def _smooth_power(r2, exponent):
    """r2^exponent for r2 >= 0, 0 at r2 = 0, with a finite (zero) gradient there."""
    positive = r2 > 0.0
    return jnp.where(positive, jnp.where(positive, r2, 1.0) ** exponent, 0.0)


def terminal_power(de, gamma, eps):
    """Phi(e') = e' (e'^2 + eps^2)^((gamma - 1)/2): |e'|^gamma sign(e') for eps = 0, smooth
    for eps > 0 (docs/derivations.md, "Nonsingular terminal SMC")."""
    return de * _smooth_power(de * de + eps * eps, 0.5 * (gamma - 1.0))


def nonsingular_terminal_surface(e, de, beta, gamma, eps):
    """s = e + Phi(e') / beta, the nonsingular terminal surface (eps = 0: s = e + |e'|^gamma
    sign(e') / beta) with 1 < gamma < 2."""
    return e + terminal_power(de, gamma, eps) / beta


def terminal_equivalent(de, gamma, eps):
    """e' / Phi'(e') = e' (e'^2 + eps^2)^((3 - gamma)/2) / (gamma e'^2 + eps^2).

    For eps = 0 this is |e'|^(2 - gamma) sign(e') / gamma: finite (2 - gamma > 0), where the
    plain terminal surface needs |e|^(q/p - 1) e', unbounded at e = 0. For eps > 0 it is
    smooth, with slope 1/eps^(gamma - 1) at e' = 0.
    """
    denominator = gamma * de * de + eps * eps
    positive = denominator > 0.0
    numerator = de * _smooth_power(de * de + eps * eps, 0.5 * (3.0 - gamma))
    return jnp.where(positive, numerator / jnp.where(positive, denominator, 1.0), 0.0)


def terminal_slope(de, gamma, eps):
    """Phi'(e') = (e'^2 + eps^2)^((gamma - 3)/2) (gamma e'^2 + eps^2), the slope of
    :func:`terminal_power` (for eps = 0: gamma |e'|^(gamma - 1), 0 at e' = 0)."""
    r2 = de * de + eps * eps
    return _smooth_power(r2, 0.5 * (gamma - 3.0)) * (gamma * de * de + eps * eps)


def _positive_power(a, exponent):
    """a^exponent for a >= 0 and a traced exponent, 0 at a = 0 with a finite gradient there,
    as exp(exponent log a) (XLA:CPU's float64 power is a call per element, its exp and log
    vector polynomials; benchmarks/README.md)."""
    positive = a > 0.0
    return jnp.where(positive, jnp.exp(exponent * jnp.log(jnp.where(positive, a, 1.0))), 0.0)


def _fast_terminal_parts(e, de, gamma, rho, eps):
    """|e|^rho and (e'^2 + eps^2)^((gamma - 1)/2), the fast terminal surface's two powers,
    shared by its surface and its equivalent term."""
    return _positive_power(jnp.abs(e), rho), _positive_power(
        de * de + eps * eps, 0.5 * (gamma - 1.0)
    )


def fast_terminal_surface(e, de, beta, gamma, c, rho, eps):
    """s = e + c |e|^rho sign(e) + Phi(e')/beta, the nonsingular fast terminal surface
    (rho > 1, 1 < gamma < 2; docs/derivations.md, "Nonsingular fast terminal SMC"); Phi is
    :func:`terminal_power`."""
    power_e, power_de = _fast_terminal_parts(e, de, gamma, rho, eps)
    return e + c * power_e * jnp.sign(e) + de * power_de / beta


def fast_terminal_equivalent(e, de, gamma, c, rho, eps):
    """(1 + c rho |e|^(rho - 1)) e'/Phi'(e'): the fast terminal law's equivalent term over
    beta. e'/Phi'(e') is :func:`terminal_equivalent`, here from the surface's power as
    e' (q / q^((gamma - 1)/2)) / (gamma e'^2 + eps^2), q = e'^2 + eps^2, and
    |e|^(rho - 1) = |e|^rho / |e|: no power beyond the surface's two."""
    power_e, power_de = _fast_terminal_parts(e, de, gamma, rho, eps)
    a = jnp.abs(e)
    q = de * de + eps * eps
    slope = 1.0 + c * rho * jnp.where(a > 0.0, power_e / jnp.where(a > 0.0, a, 1.0), 0.0)
    den = gamma * de * de + eps * eps
    ok = (den > 0.0) & (power_de > 0.0)
    ratio = jnp.where(ok, de * (q / jnp.where(ok, power_de, 1.0)) / jnp.where(ok, den, 1.0), 0.0)
    return slope * ratio
