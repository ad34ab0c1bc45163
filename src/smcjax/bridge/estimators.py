"""The estimators' sampled updates in NumPy, for the real-time loop: the twin of
``smcjax.estimators`` (which needs JAX), equal to it to rounding on the same inputs.

* :func:`levant_step`: Livne and Levant's (2014) discrete form of Levant's differentiator,
  z_i(k+1) = sum_(j=0..n-i) tau^j/j! z_(i+j)(k) - tau k_i L^((i+1)/(n+1)) [e]^((n-i)/(n+1)),
  e = z_0(k) - y(k), [e]^p = |e|^p sign(e);
* :func:`zoh`, :func:`zoh_step`: the exact zero-order-hold update of the linear observer with
  every pole at -p, z(k+1) = phi z(k) + gamma_y y(k) + gamma_w w(k), and from it
  :func:`high_gain_zoh` / :func:`high_gain_step` (poles at -omega/eps) and :func:`eso_zoh` /
  :func:`eso_step` (the extended state observer, bandwidth omega_o, input gain b0).

The constants (Levant's gains, the binomial gains, the nilpotent matrices) come from the
JAX-free ``smcjax._spec.estimators``, the same numbers the JAX code uses. Each function
evaluates its terms in the JAX version's order. Derivations: docs/derivations.md,
"Levant's differentiator" and "Linear observers".
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._spec.errors import ConfigError
from .._spec.estimators import (
    SERIES_BELOW,
    SERIES_TERMS,
    EsoParams,
    HighGainParams,
    check_order,
    check_relative_degree,
    eso_size,
    high_gain_size,
    levant_exponents,
    levant_gains,
    observer_nilpotent_powers,
    observer_pole_gains,
    taylor_coefficients,
)


def signed_power(e: float, p: float) -> float:
    """[e]^p = |e|^p sign(e), 0 at e = 0 (p = 0: sign(e))."""
    if e == 0.0:
        return 0.0
    return float(np.abs(e) ** p * np.sign(e))


def _checked(z, order) -> tuple[int, np.ndarray]:
    n = check_order(order)
    z = np.asarray(z, dtype=float)
    if z.shape != (n + 1,):
        raise ConfigError(f"z must have shape ({n + 1},) for order {n}, got {z.shape}")
    return n, z


def _corrections(z: np.ndarray, y: float, L: float, n: int) -> np.ndarray:
    e = z[0] - y
    gains = levant_gains(n)
    powers = levant_exponents(n)
    return np.array(
        [gains[i] * L ** ((i + 1) / (n + 1)) * signed_power(e, powers[i]) for i in range(n + 1)]
    )


def levant_rate(z, y: float, L: float, order: int) -> np.ndarray:
    """The continuous-time z' of Levant's differentiator (non-recursive form)."""
    n, z = _checked(z, order)
    return np.concatenate([z[1:], [0.0]]) - _corrections(z, y, L, n)


def levant_step(z, y: float, L: float, order: int, tau: float) -> np.ndarray:
    """z(k+1) from z(k) and the sample y(k): Livne and Levant's (2014) discrete form."""
    n, z = _checked(z, order)
    corrections = _corrections(z, y, L, n)
    taylor = taylor_coefficients(n)
    rows = []
    for i in range(n + 1):
        acc = 0.0
        for j in range(n - i, 0, -1):
            acc = acc + taylor[j] * tau**j * z[i + j]
        rows.append(z[i] + acc - tau * corrections[i])
    return np.array(rows)


class Zoh(NamedTuple):
    """The exact sampled form z(k+1) = phi z(k) + gamma_y y(k) + gamma_w w(k)."""

    phi: np.ndarray
    gamma_y: np.ndarray
    gamma_w: np.ndarray


def pole_gains(size: int, pole: float) -> np.ndarray:
    """l_i = C(m, i + 1) p^(i+1): every pole of the m-state observer at -p."""
    return np.asarray(observer_pole_gains(size)) * pole ** np.arange(1, size + 1)


def observer_rate(z, y: float, w: float, pole: float, input_row: int) -> np.ndarray:
    """z' of the m-state observer with its poles at -``pole``, ``w`` entering ``input_row``."""
    z = np.asarray(z, dtype=float)
    size = z.shape[0]
    chain = np.concatenate([z[1:], [0.0]])
    return chain + pole_gains(size, pole) * (y - z[0]) + w * np.eye(size)[input_row]


def _exponential_terms(x: float, size: int) -> np.ndarray:
    terms = [np.exp(-x)]
    for j in range(1, size):
        terms.append(terms[-1] * x / j)
    return np.array(terms)


def _integral_terms(x: float, size: int) -> np.ndarray:
    if x < SERIES_BELOW:
        t = 1.0
        for i in range(1, SERIES_TERMS - size):
            t = 1.0 + x / (SERIES_TERMS - i + 1) * t
        tails = []
        for k in range(size, 0, -1):
            t = 1.0 + x / (k + 1) * t
            tails.append(t)
        tails = tails[::-1]
        series, c = [], np.exp(-x)
        for j in range(size):
            if j:
                c = c * x / (j + 1)
            series.append(c * tails[j])
        return np.array(series)
    partial, closed = 0.0, []
    for e in _exponential_terms(x, size):
        partial = partial + e
        closed.append((1.0 - partial) / x)
    return np.array(closed)


def zoh(size: int, pole: float, tau: float, input_row: int, input_gain: float = 1.0) -> Zoh:
    """The exact zero-order-hold form of the m-state observer over ``tau`` (as the JAX one)."""
    powers = np.asarray(observer_nilpotent_powers(size))
    x = pole * tau
    exp_sum = np.tensordot(_exponential_terms(x, size), powers, axes=1)
    int_sum = np.tensordot(_integral_terms(x, size), powers, axes=1)
    scale = pole ** np.arange(size)
    phi = scale[:, None] * exp_sum / scale[None, :]
    c = np.asarray(observer_pole_gains(size))
    gamma_y = x * scale * (int_sum @ c)
    gamma_w = input_gain * tau * (scale / scale[input_row]) * int_sum[:, input_row]
    return Zoh(phi, gamma_y, gamma_w)


def zoh_step(form: Zoh, z, y: float, w: float = 0.0) -> np.ndarray:
    """z(k+1) = phi z(k) + gamma_y y(k) + gamma_w w(k)."""
    return form.phi @ np.asarray(z, dtype=float) + form.gamma_y * y + form.gamma_w * w


def high_gain_zoh(params: HighGainParams, relative_degree: int, tau: float) -> Zoh:
    """The high-gain observer's sampled form: r states, poles at -omega/eps, phi0 in row r-1."""
    r = check_relative_degree(relative_degree)
    return zoh(r, params.omega / params.eps, tau, r - 1)


def high_gain_rate(z, y: float, params: HighGainParams, phi0: float = 0.0) -> np.ndarray:
    """z' of the high-gain observer (``z`` of shape (r,))."""
    r = high_gain_size(z)
    return observer_rate(z, y, phi0, params.omega / params.eps, r - 1)


def high_gain_step(z, y: float, params: HighGainParams, tau: float, phi0: float = 0.0):
    """z(k+1) of the high-gain observer (``z`` of shape (r,)), y and phi0 held over ``tau``."""
    return zoh_step(high_gain_zoh(params, high_gain_size(z), tau), z, y, phi0)


def eso_zoh(params: EsoParams, relative_degree: int, tau: float) -> Zoh:
    """The ESO's sampled form: r + 1 states, poles at -omega_o, b0 u in row r - 1."""
    r = check_relative_degree(relative_degree)
    return zoh(r + 1, params.omega_o, tau, r - 1, params.b0)


def eso_rate(z, y: float, u: float, params: EsoParams) -> np.ndarray:
    """z' of the ESO (``z`` of shape (r + 1,))."""
    r = eso_size(z)
    return observer_rate(z, y, params.b0 * u, params.omega_o, r - 1)


def eso_step(z, y: float, u: float, params: EsoParams, tau: float) -> np.ndarray:
    """z(k+1) of the ESO (``z`` of shape (r + 1,)), y and u held over ``tau``."""
    return zoh_step(eso_zoh(params, eso_size(z), tau), z, y, u)


def eso_disturbance(z) -> float:
    """The estimate of the total disturbance f: the last state."""
    return float(np.asarray(z)[-1])
