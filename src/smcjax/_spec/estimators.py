"""The estimators' JAX-free facts, one definition for the JAX estimators (``smcjax.estimators``)
and their NumPy twin (``smcjax.bridge.estimators``): Levant's coefficients, the linear
observers' gains and the integer matrices of their exact sampled form, and the checks of
their parameters. Pure Python (no JAX, no NumPy), so that both implementations read the same
constants, bit for bit. The derivations are in docs/derivations.md, "Levant's differentiator"
and "Linear observers".
"""

import math
from numbers import Integral, Real
from typing import Any, NamedTuple

from .errors import ConfigError

#: Levant's recursive coefficients lambda_0, ..., lambda_5 (Levant 2003, "Higher-order sliding
#: modes, differentiation and output-feedback control", Int. J. Control 76(9/10), section 3:
#: "lambda_0 = 1.1, lambda_1 = 1.5, lambda_2 = 2, lambda_3 = 3, lambda_4 = 5, lambda_5 = 8 is
#: a possible choice for n <= 5"). The differentiator of order n uses lambda_0, ..., lambda_n.
LEVANT_LAMBDAS = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)

#: The differentiator orders with published coefficients.
LEVANT_ORDERS = tuple(range(1, len(LEVANT_LAMBDAS)))

#: The relative degrees the linear observers accept (those of Levant's orders).
OBSERVER_RELATIVE_DEGREES = LEVANT_ORDERS


def check_order(order, *, what: str = "order", valid=LEVANT_ORDERS) -> int:
    """``order`` as an int if it is one of ``valid``, else a one-line :class:`ConfigError`."""
    if isinstance(order, bool) or not isinstance(order, Integral) or int(order) not in valid:
        choices = ", ".join(str(v) for v in valid)
        raise ConfigError(f"{what} must be one of {choices}, got {order!r}")
    return int(order)


def check_positive(value, what: str) -> float:
    """``value`` as a float if it is a finite real number > 0, else a one-line ConfigError.

    Only for concrete numbers: a traced value (under ``jax.jit`` or ``jax.grad``) is the
    caller's to skip.
    """
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigError(f"{what} must be a finite number > 0, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and number > 0.0):
        raise ConfigError(f"{what} must be a finite number > 0, got {number!r}")
    return number


def levant_gains(order: int) -> tuple[float, ...]:
    """The gains k_0, ..., k_n of the non-recursive form of Levant's differentiator of order n.

    The recursive form (Levant 2003) with lambda_n, ..., lambda_0 is the non-recursive one

        z_i' = -k_i L^((i+1)/(n+1)) |z_0 - y|^((n-i)/(n+1)) sign(z_0 - y) + z_(i+1)

    with k_0 = lambda_n and k_i = lambda_(n-i) k_(i-1)^((n-i)/(n-i+1)) (docs/derivations.md,
    "Levant's differentiator"): for n = 2, (2, 2.12, 1.1); for n = 3, (3, 4.16, 3.06, 1.1).
    """
    n = check_order(order)
    gains = [LEVANT_LAMBDAS[n]]
    for i in range(1, n + 1):
        gains.append(LEVANT_LAMBDAS[n - i] * gains[-1] ** ((n - i) / (n - i + 1)))
    return tuple(gains)


def levant_exponents(order: int) -> tuple[float, ...]:
    """The powers (n - i)/(n + 1) of |z_0 - y| in the i-th equation, i = 0, ..., n."""
    n = check_order(order)
    return tuple((n - i) / (n + 1) for i in range(n + 1))


def taylor_coefficients(order: int) -> tuple[float, ...]:
    """1/j! for j = 0, ..., n: the Taylor terms of the discrete differentiator."""
    n = check_order(order)
    return tuple(1.0 / math.factorial(j) for j in range(n + 1))


def observer_pole_gains(size: int) -> tuple[float, ...]:
    """c_i = C(m, i + 1), i = 0, ..., m - 1: the gains l_i = c_i p^(i+1) that place every pole
    of an m-state observer on a chain of integrators at -p, from (s + p)^m."""
    return tuple(float(math.comb(size, i + 1)) for i in range(size))


def observer_nilpotent_powers(size: int) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """The integer matrices N^0, ..., N^(m-1), N = M~ + I, M~ the observer matrix scaled to the
    pole p = 1 (companion of (s + 1)^m: -C(m, i + 1) in column 0, ones above the diagonal).

    N is nilpotent, N^m = 0 (Cayley-Hamilton), so exp(x M~) = e^(-x) sum_j x^j N^j / j!
    exactly (docs/derivations.md, "Linear observers"). Integer entries: exact in float64.
    """
    c = [math.comb(size, i + 1) for i in range(size)]
    n = [[0] * size for _ in range(size)]
    for i in range(size):
        n[i][0] -= c[i]
        n[i][i] += 1
        if i + 1 < size:
            n[i][i + 1] += 1
    power = [[int(i == j) for j in range(size)] for i in range(size)]
    powers = []
    for _ in range(size):
        powers.append(tuple(tuple(float(v) for v in row) for row in power))
        power = [
            [sum(power[i][k] * n[k][j] for k in range(size)) for j in range(size)]
            for i in range(size)
        ]
    return tuple(powers)


#: Below this x = p tau the exact sampled form's integrals G_j(x) are summed as their series
#: (all terms positive), from it on from their closed form (no cancellation there).
SERIES_BELOW = 16.0
#: Series terms: at x = 16 the last is below 1e-23 of the sum.
SERIES_TERMS = 80


class HighGainParams(NamedTuple):
    """The high-gain observer's parameters (a pytree in JAX: each may be traced, tuned,
    vmapped; floats in the NumPy bridge).

    Attributes
    ----------
    eps : float
        The small parameter, > 0: the poles are at -omega/eps.
    omega : float
        The poles' scale at eps = 1, > 0; default 1.
    """

    eps: Any
    omega: Any = 1.0


class EsoParams(NamedTuple):
    """The extended state observer's parameters (a pytree in JAX: each may be traced, tuned,
    vmapped; floats in the NumPy bridge).

    Attributes
    ----------
    omega_o : float
        The observer bandwidth, > 0: every pole at -omega_o.
    b0 : float
        The nominal input gain in y^(r) = f + b0 u; default 1.
    """

    omega_o: Any
    b0: Any = 1.0


def high_gain_size(z) -> int:
    """The relative degree r of a high-gain observer state ``z`` (r states), checked."""
    return check_order(
        len(z),
        what="high-gain observer state size (the relative degree)",
        valid=OBSERVER_RELATIVE_DEGREES,
    )


def eso_size(z) -> int:
    """The relative degree r of an ESO state ``z`` (r + 1 states), checked."""
    sizes = tuple(r + 1 for r in OBSERVER_RELATIVE_DEGREES)
    return check_order(len(z), what="ESO state size (relative degree + 1)", valid=sizes) - 1


def check_relative_degree(relative_degree) -> int:
    """``relative_degree`` as an int if the observers accept it, else a ConfigError."""
    return check_order(relative_degree, what="relative degree", valid=OBSERVER_RELATIVE_DEGREES)
