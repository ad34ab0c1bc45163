"""Reaching laws: the prescribed dynamics s' (or s'') of the sliding variable.

Each returns the right-hand side of the law. ``sw`` is the switching function already applied
(sign(s), sat(s/phi) or tanh(s/phi)), so each law is written once for every chattering treatment.
|s|^alpha with alpha in [0, 2] is accepted as the thesis allows (3.16); only alpha < 1 gives
finite-time reaching (docs/derivations.md, "Switching functions and reaching laws").
"""

import jax.numpy as jnp


def _abs_pow(s, alpha):
    """|s|^alpha with 0^alpha = 0 for alpha > 0 and a finite gradient at s = 0.

    A Python ``alpha`` (the usual case: a controller setting) is specialised at trace time, so
    the hot path carries no select for it; alpha = 1/2 compiles to a square root.
    """
    if isinstance(alpha, int | float):
        if alpha == 0:
            return jnp.ones_like(s)
        if alpha == 1:
            return jnp.abs(s)
    a = jnp.abs(s)
    positive = a > 0.0
    safe = jnp.where(positive, a, 1.0)
    power = jnp.sqrt(safe) if isinstance(alpha, float) and alpha == 0.5 else safe**alpha
    if isinstance(alpha, int | float):
        return jnp.where(positive, power, 0.0)
    return jnp.where(positive, power, jnp.where(alpha == 0, 1.0, 0.0))


def constant_rate(sw, eps):
    """s' = -eps sw(s) (2.22)."""
    return -eps * sw


def exponential(s, sw, eps, k):
    """s' = -eps sw(s) - k s (2.23)."""
    return -eps * sw - k * s


def power_rate(s, sw, k, alpha):
    """s' = -k |s|^alpha sw(s) (2.24)."""
    return -k * _abs_pow(s, alpha) * sw


def general(sw, eps, f_of_s):
    """s' = -eps sw(s) - f(s) with f(0) = 0 and s f(s) > 0 (2.25); ``f_of_s`` is f(s)."""
    return -eps * sw - f_of_s


def power_rate_exponential(s, sw, k, ksc, alpha):
    """s' = -k s - ksc |s|^alpha sw(s), the thesis's proposed law (3.16)."""
    return -k * s - ksc * _abs_pow(s, alpha) * sw


def second_order(s, ds, sw_s, sw_ds, k1, k2, eps1, eps2, alpha):
    """s'' = -k1 s' - k2 s - eps1 |s|^alpha sw(s) - eps2 |s|^alpha sw(s') (4.12).

    The printed law has ``sign|s'|``, which is always +1 or 0; the twisting-type term meant is
    sign(s') (docs/derivations.md, "Switching functions and reaching laws"), used here.
    """
    power = _abs_pow(s, alpha)
    return -k1 * ds - k2 * s - eps1 * power * sw_s - eps2 * power * sw_ds


def first_order_pd(s, sw, k1, eps1, alpha):
    """s' = -k1 s - eps1 |s|^alpha sw(s), the PD-surface law (4.13)."""
    return -k1 * s - eps1 * _abs_pow(s, alpha) * sw


def super_twisting(s, sw, v, k1):
    """s' = -k1 |s|^(1/2) sw(s) + v with v' = -k2 sw(s), the super-twisting algorithm
    (docs/derivations.md, "Beyond the thesis"); ``v`` is the law's integral state."""
    return -k1 * _abs_pow(s, 0.5) * sw + v


def _positive_power(a, exponent):
    """a^exponent for a >= 0 and a traced exponent > 0 (a tuned gain), 0 at a = 0 with a
    finite gradient there, as exp(exponent log a): XLA:CPU evaluates float64 exp and log as
    vector polynomials, its power as a call per element, about ten times slower
    (benchmarks/README.md)."""
    positive = a > 0.0
    return jnp.where(positive, jnp.exp(exponent * jnp.log(jnp.where(positive, a, 1.0))), 0.0)


def bi_power(s, sw, k1, k2, p, q):
    """s' = -(k1 |s|^p + k2 |s|^q) sw(s), 0 < p < 1 < q: the fixed-time bi-power law, whose
    reaching time is below 1/(k1 (1 - p)) + 1/(k2 (q - 1)) from any s(0) (docs/derivations.md,
    "Fixed-time SMC")."""
    a = jnp.abs(s)
    return -(k1 * _positive_power(a, p) + k2 * _positive_power(a, q)) * sw


def predefined_time(s, sw, Tc, p):
    """s' = -(1 / (p Tc)) exp(|s|^p) |s|^(1 - p) sw(s), 0 < p < 1: the reaching time is
    Tc (1 - exp(-|s(0)|^p)) < Tc from any s(0) (docs/derivations.md, "Predefined-time SMC")."""
    return -predefined_time_height(s, Tc, p) * sw


def predefined_time_height(s, Tc, p):
    """(1 / (p Tc)) exp(|s|^p) |s|^(1 - p), the height of :func:`predefined_time`'s term
    (0 at s = 0), with |s|^(1 - p) = |s| / |s|^p: one power, not two."""
    a = jnp.abs(s)
    w = _positive_power(a, p)
    positive = w > 0.0
    return jnp.exp(w) * jnp.where(positive, a / jnp.where(positive, w, 1.0), 0.0) / (p * Tc)
