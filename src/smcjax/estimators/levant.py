"""Levant's arbitrary-order robust exact differentiator, continuous and sampled (orders 1..5).

The differentiator of order n estimates y, y', ..., y^(n) of a signal whose (n+1)-th
derivative is bounded by L, in finite time and exactly without noise (Levant 2003). In its
non-recursive form (docs/derivations.md, "Levant's differentiator"), with e = z_0 - y and
the signed power [e]^p = |e|^p sign(e):

    z_i' = -k_i L^((i+1)/(n+1)) [e]^((n-i)/(n+1)) + z_(i+1),   i = 0, ..., n - 1,
    z_n' = -k_n L sign(e),

the gains k_i following from Levant's recursive lambdas (``smcjax._spec.estimators``). The
sampled form is Livne and Levant's (2014), whose Taylor terms keep the continuous form's
accuracy:

    z_i(k+1) = sum_(j=0..n-i) tau^j/j! z_(i+j)(k) - tau k_i L^((i+1)/(n+1)) [e]^((n-i)/(n+1)).

Pure functions of arrays: jit-, vmap- and grad-able, with the gradient at e = 0 finite (0).
"""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._spec.errors import ConfigError
from .._spec.estimators import check_order, levant_exponents, levant_gains, taylor_coefficients
from .base import (
    AbstractEstimator,
    Wiring,
    filled_estimate,
    signal_initial_state,
    signal_state_names,
)


def signed_power(e, p: float):
    """[e]^p = |e|^p sign(e), with value 0 and derivative 0 at e = 0.

    For 0 < p < 1 the derivative p |e|^(p-1) is unbounded at e = 0, and ``jnp.abs(e)**p``
    differentiated there gives inf * 0 = NaN: the power is evaluated at a safe 1 where e = 0
    and its value replaced by 0, so that neither branch of the ``where`` is NaN (the
    gradient of a ``where`` is the sum of both branches' masked gradients). p = 0 is sign(e).
    """
    e = jnp.asarray(e)
    zero = e == 0.0
    safe = jnp.where(zero, 1.0, e)
    return jnp.where(zero, 0.0, jnp.abs(safe) ** p * jnp.sign(safe))


def _checked(z, order):
    n = check_order(order)
    z = jnp.asarray(z)
    if not jnp.issubdtype(z.dtype, jnp.floating):
        z = z.astype(float)
    if z.shape != (n + 1,):
        raise ConfigError(f"z must have shape ({n + 1},) for order {n}, got {z.shape}")
    return n, z


def _corrections(z, y, L, n):
    """k_i L^((i+1)/(n+1)) [z_0 - y]^((n-i)/(n+1)), i = 0, ..., n (the output injection)."""
    e = z[0] - y
    gains = levant_gains(n)
    powers = levant_exponents(n)
    return jnp.stack(
        [gains[i] * L ** ((i + 1) / (n + 1)) * signed_power(e, powers[i]) for i in range(n + 1)]
    )


def levant_rate(z, y, L, order: int):
    """The continuous-time right-hand side z' of Levant's differentiator of order ``order``.

    Parameters
    ----------
    z : array, shape (order + 1,)
        The estimates of y, y', ..., y^(order).
    y : float or scalar array
        The signal's value now.
    L : float or scalar array
        A bound on |y^(order + 1)| (> 0).
    order : int
        1 to 5 (static).

    Returns
    -------
    array, shape (order + 1,)
        z' (non-recursive form, docs/derivations.md "Levant's differentiator").
    """
    n, z = _checked(z, order)
    chain = jnp.concatenate([z[1:], jnp.zeros((1,), z.dtype)])
    return chain - _corrections(z, y, L, n)


def levant_step(z, y, L, order: int, tau):
    """One sample of Livne and Levant's (2014) discrete differentiator of order ``order``.

    z(k+1) from z(k) and the sample y(k) taken at t_k, ``tau`` after which comes the next:

        z_i(k+1) = sum_(j=0..n-i) tau^j/j! z_(i+j)(k) - tau k_i L^((i+1)/(n+1)) [e]^((n-i)/(n+1))

    with e = z_0(k) - y(k).

    The Taylor sum is what the estimates would do over the sample if y were a polynomial of
    degree n, so on such a y the step is exact; the plain explicit Euler step (only j <= 1)
    loses the continuous form's accuracy for order >= 2 (docs/derivations.md).

    Parameters
    ----------
    z : array, shape (order + 1,)
        The estimates at t_k.
    y : float or scalar array
        The sample y(t_k).
    L : float or scalar array
        A bound on |y^(order + 1)| (> 0).
    order : int
        1 to 5 (static).
    tau : float or scalar array
        The sampling period (> 0).

    Returns
    -------
    array, shape (order + 1,)
        The estimates at t_(k+1).
    """
    n, z = _checked(z, order)
    corrections = _corrections(z, y, L, n)
    taylor = taylor_coefficients(n)
    # The same order of operations as the NumPy twin (smcjax.bridge.estimators), term by
    # term from the highest power of tau down, so that both round alike.
    rows = []
    for i in range(n + 1):
        acc = jnp.zeros((), z.dtype)
        for j in range(n - i, 0, -1):
            acc = acc + taylor[j] * tau**j * z[i + j]
        rows.append(z[i] + acc - tau * corrections[i])
    return jnp.stack(rows)


class Levant(AbstractEstimator):
    """Levant's differentiator on each measured signal, in the closed loop (``[estimator]
    kind = "levant"``).

    One differentiator of order ``order`` per measured signal: its z_0, ..., z_order estimate
    the signal and its derivatives, which fill the plant's states along its derivative chains
    (``Wiring.fill``). Continuous mode integrates :func:`levant_rate` with the plant; sampled
    mode steps :func:`levant_step` at each sample (the estimate the law reads at t_k is z(k),
    from the samples before t_k). It starts at z_0 = the first reading, every derivative 0.
    """

    name: ClassVar[str] = "levant"
    parameter_names: ClassVar[tuple[str, ...]] = ("L",)

    wiring: Wiring = eqx.field(static=True)
    order: int = eqx.field(static=True, default=2)
    L: float = eqx.field(static=True, default=50.0)

    @property
    def state_names(self) -> tuple[str, ...]:
        return signal_state_names(self.wiring, self.order)

    def init_state(self, y0, x0):
        return signal_initial_state(self.wiring, self.order, y0)

    def estimate(self, state, y, parameters):
        return filled_estimate(state, self.wiring)

    def rate(self, state, y, u, known, parameters):
        return jnp.stack(
            [levant_rate(z, y[j], parameters["L"], self.order) for j, z in enumerate(state)]
        )

    def sample_update(self, state, y, u, known, parameters, sample_time):
        L = parameters["L"]
        return jnp.stack(
            [levant_step(z, y[j], L, self.order, sample_time) for j, z in enumerate(state)]
        )
