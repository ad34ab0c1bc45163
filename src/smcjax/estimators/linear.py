"""The linear observer on a chain of integrators with every pole at -p, continuous and sampled.

The high-gain observer (``high_gain``) and the linear extended state observer (``eso``) are
both this observer of m states z_0, ..., z_(m-1), fed the measured y = z_0 and one input w
that enters row q (docs/derivations.md, "Linear observers"):

    z_i' = z_(i+1) + l_i (y - z_0) + [i = q] w,      (z_m = 0),
    l_i = C(m, i + 1) p^(i+1),

whose characteristic polynomial is (s + p)^m. Sampled, with y and w held between the samples
(the sampled loop holds u, and the sample y(t_k) is all the estimator has until t_(k+1)),
the update is the exact zero-order-hold solution

    z(k+1) = Phi z(k) + gamma_y y(k) + gamma_w w(k),

closed-form because the observer matrix minus -p I is nilpotent: stable for every p tau,
where forward Euler diverges once p tau > 2 and so would bound the gains a tuner may try.
"""

from typing import NamedTuple

import jax.numpy as jnp
from jax import lax
from jaxtyping import Array

from .._spec.estimators import (
    SERIES_BELOW,
    SERIES_TERMS,
    observer_nilpotent_powers,
    observer_pole_gains,
)


class Zoh(NamedTuple):
    """The exact sampled form z(k+1) = phi z(k) + gamma_y y(k) + gamma_w w(k).

    Attributes
    ----------
    phi : array, shape (m, m)
        exp(M tau), M the observer matrix.
    gamma_y : array, shape (m,)
        int_0^tau exp(M s) ds l: the measured signal's input.
    gamma_w : array, shape (m,)
        int_0^tau exp(M s) ds b: the known input's (b: the input row, times b0 for the ESO).
    """

    phi: Array
    gamma_y: Array
    gamma_w: Array


def pole_gains(size: int, pole):
    """l_i = C(m, i + 1) p^(i+1), i = 0, ..., m - 1: every pole of the observer at -p."""
    c = jnp.asarray(observer_pole_gains(size))
    return c * pole ** jnp.arange(1, size + 1)


def observer_rate(z, y, w, pole, input_row: int):
    """z' of the m-state observer (m = ``z.shape[0]``) with its poles at -``pole``.

    Parameters
    ----------
    z : array, shape (m,)
        The estimates.
    y : float or scalar array
        The measured z_0.
    w : float or scalar array
        The known input, added to row ``input_row``'s rate.
    pole : float or scalar array
        p > 0.
    input_row : int
        q, 0 <= q < m (static).
    """
    z = jnp.asarray(z)
    size = z.shape[0]
    chain = jnp.concatenate([z[1:], jnp.zeros((1,), z.dtype)])
    return chain + pole_gains(size, pole) * (y - z[0]) + w * jnp.eye(size)[input_row]


def _exponential_terms(x, size):
    """E_j(x) = e^(-x) x^j / j!, j = 0, ..., m - 1 (by E_j = E_(j-1) x / j)."""
    terms = [jnp.exp(-x)]
    for j in range(1, size):
        terms.append(terms[-1] * x / j)
    return jnp.stack(terms)


def _integral_terms(x, size):
    """G_j(x) = int_0^1 e^(-x u) (x u)^j / j! du, j = 0, ..., m - 1 (docs/derivations.md).

    For x < SERIES_BELOW, G_j = e^(-x) x^j/(j+1)! T_(j+1), T_k = sum_(k' >= k) x^(k'-k) k!/k'!
    the series' positive terms summed from the smallest up by T_k = 1 + x/(k+1) T_(k+1)
    (SERIES_TERMS of them). From there on G_j = (1 - sum_(k <= j) E_k(x)) / x, whose
    subtraction loses nothing at such x. Each branch is evaluated at a safe x, so that neither
    overflows nor divides by 0 where it is not used (a NaN would reach the gradient through
    the ``where``).
    """
    small = x < SERIES_BELOW
    xs = jnp.where(small, x, 0.0)

    def term(i, t):
        return 1.0 + xs / (SERIES_TERMS - i + 1) * t  # T_k from T_(k+1), k = K - i

    # T_K = 1, then T_(K-1), ..., T_(m+1) in the loop and T_m, ..., T_1 kept.
    t = lax.fori_loop(1, SERIES_TERMS - size, term, jnp.ones((), xs.dtype))
    tails = []
    for k in range(size, 0, -1):
        t = 1.0 + xs / (k + 1) * t
        tails.append(t)
    tails = tails[::-1]  # T_1, ..., T_m
    series, c = [], jnp.exp(-xs)  # c = e^(-x) x^j / (j+1)!
    for j in range(size):
        if j:
            c = c * xs / (j + 1)
        series.append(c * tails[j])
    xc = jnp.where(small, SERIES_BELOW, x)
    partial, closed = 0.0, []
    for e in _exponential_terms(xc, size):
        partial = partial + e
        closed.append((1.0 - partial) / xc)
    return jnp.where(small, jnp.stack(series), jnp.stack(closed))


def zoh(size: int, pole, tau, input_row: int, input_gain=1.0) -> Zoh:
    """The exact zero-order-hold form of the m-state observer over a sample ``tau``.

    With D = diag(p^i) and N the integer nilpotent matrix of
    ``smcjax._spec.estimators.observer_nilpotent_powers``, x = p tau:

        phi     = D (sum_j E_j(x) N^j) D^-1,
        gamma_y = x D (sum_j G_j(x) N^j) c,           c_i = C(m, i + 1),
        gamma_w = tau p^-q D (sum_j G_j(x) N^j) e_q   (times ``input_gain``).

    Parameters
    ----------
    size : int
        m, the number of states (static).
    pole : float or scalar array
        p > 0.
    tau : float or scalar array
        The sampling period (> 0).
    input_row : int
        q, the row the known input enters (static).
    input_gain : float or scalar array, optional
        A factor on the known input (the ESO's b0); default 1.
    """
    powers = jnp.asarray(observer_nilpotent_powers(size))  # (m, m, m): N^j
    x = pole * tau
    exp_sum = jnp.tensordot(_exponential_terms(x, size), powers, axes=1)
    int_sum = jnp.tensordot(_integral_terms(x, size), powers, axes=1)
    scale = pole ** jnp.arange(size)  # the diagonal of D
    phi = scale[:, None] * exp_sum / scale[None, :]
    c = jnp.asarray(observer_pole_gains(size))
    gamma_y = x * scale * (int_sum @ c)
    gamma_w = input_gain * tau * (scale / scale[input_row]) * int_sum[:, input_row]
    return Zoh(phi, gamma_y, gamma_w)


def zoh_step(form: Zoh, z, y, w=0.0):
    """z(k+1) = phi z(k) + gamma_y y(k) + gamma_w w(k)."""
    return form.phi @ jnp.asarray(z) + form.gamma_y * y + form.gamma_w * w
