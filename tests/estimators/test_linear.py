"""The repeated-pole linear observer (``smcjax.estimators.linear``): its poles are all at -p,
its sampled form is the exact zero-order hold of its own rate (against a 60-digit matrix
exponential of the rate's Jacobians), it settles where the continuous observer does, and it
jits, vmaps and differentiates on both sides of the series' switch."""

import functools
import math
from decimal import Decimal, getcontext

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import example, given, settings
from hypothesis import strategies as st

from smcjax._spec.estimators import SERIES_BELOW
from smcjax.estimators import observer_rate, pole_gains, zoh, zoh_step

HYPOTHESIS = settings(max_examples=30, deadline=None, database=None)
# The rows the known input enters: the last (high-gain observer), the one before (ESO).
SIZES_AND_ROWS = st.integers(1, 6).flatmap(
    lambda m: st.tuples(st.just(m), st.sampled_from(sorted({m - 1, max(m - 2, 0)})))
)
# One compilation per (size, row), the values traced.
ZOH = jax.jit(zoh, static_argnums=(0, 3))


@functools.partial(jax.jit, static_argnums=(0, 2))
def _jacobians(size, pole, row):
    return jax.jacfwd(observer_rate, argnums=(0, 1, 2))(jnp.zeros(size), 0.0, 0.0, pole, row)


def _matrices(size, pole, row):
    """M, l, b of z' = M z + l y + b w, read off ``observer_rate`` by its Jacobians."""
    return tuple(np.asarray(j) for j in _jacobians(size, pole, row))


def _companion(size):
    """M / p in the coordinates z_i / p^i: -C(m, i + 1) in column 0, ones above the
    diagonal (integers), the companion matrix of (s + 1)^m."""
    m = np.diag(np.ones(size - 1), 1)
    m[:, 0] -= [math.comb(size, i + 1) for i in range(size)]
    return m


@HYPOTHESIS
@given(SIZES_AND_ROWS, st.floats(0.01, 1e4))
def test_every_pole_is_at_minus_p(size_row, pole):
    size, row = size_row
    m, l, b = _matrices(size, pole, row)
    # The characteristic polynomial's coefficients are (s + p)^m's, C(m, k) p^k.
    expected = [math.comb(size, k) * pole**k for k in range(size + 1)]
    np.testing.assert_allclose(np.poly(m), expected, rtol=1e-9)
    # Exactly: in the coordinates z_i / p^i the rate is p times the integer companion matrix.
    d = pole ** np.arange(size)
    np.testing.assert_allclose(m / d[:, None] * d[None, :], pole * _companion(size), rtol=1e-14)
    np.testing.assert_allclose(
        l / d, pole * np.array([math.comb(size, i + 1) for i in range(size)]), rtol=1e-14
    )
    np.testing.assert_array_equal(b, np.eye(size)[row])
    np.testing.assert_allclose(l, pole_gains(size, pole), rtol=1e-15)


def _decimal_expm(a, digits=60):
    """exp(a) of a matrix of Decimals in ``digits``-digit arithmetic: scaling to a norm below
    1/2, a Taylor series to below 10^-digits, then squaring. A generic method, with none of
    the observer's structure, and accurate where SciPy's float64 expm of these matrices is
    not (p tau of tens: the result is ~e^-(p tau) of the matrix's size, ~p tau C(m, k))."""
    n = len(a)
    norm = max(sum(abs(v) for v in row) for row in a)
    squarings = max(0, math.ceil(math.log2(float(norm)) + 1)) if norm > 0 else 0
    a = [[v / 2**squarings for v in row] for row in a]

    def mul(x, y):
        return [[sum(x[i][k] * y[k][j] for k in range(n)) for j in range(n)] for i in range(n)]

    result = [[Decimal(int(i == j)) for j in range(n)] for i in range(n)]
    term = result
    for k in range(1, 200):
        term = [[v / k for v in row] for row in mul(term, a)]
        result = [
            [r + t for r, t in zip(rr, tt, strict=True)]
            for rr, tt in zip(result, term, strict=True)
        ]
        if max(abs(v) for row in term for v in row) < Decimal(10) ** -digits:
            break
    for _ in range(squarings):
        result = mul(result, result)
    return np.array([[float(v) for v in row] for row in result])


def _assert_close(got, want, rtol=1e-12):
    """Norm-wise: each entry within rtol of the largest. An entry may be a near-cancellation
    (1e-17 of the largest, where no method has a relative digit), hence not entry-wise."""
    assert np.abs(got - want).max() <= rtol * np.abs(want).max(), (got, want)


@HYPOTHESIS
@given(SIZES_AND_ROWS, st.floats(0.1, 1e4), st.floats(1e-4, 1e-2), st.floats(0.1, 5.0))
@example((6, 4), 16.0 / 1e-3, 1e-3, 1.0)  # p tau at the switch from the series
@example((6, 4), 1e4, 1e-2, 1.0)  # p tau = 100
@example((3, 1), 15.999 / 1e-3, 1e-3, 1.0)
def test_the_sampled_form_is_the_exact_zero_order_hold_of_the_rate(size_row, pole, tau, gain):
    """Against exp of [[M, l, b], [0, 0, 0]] tau (y and w held), in the coordinates z_i / p^i
    where M tau = p tau times the integer companion matrix (the rate's Jacobians, tested
    above) and every entry is of order one. The reference is built exactly in 60 digits: the
    repeated pole is a Jordan block, whose exponential a rounding of M in the 16th digit
    would move in the 11th."""
    size, row = size_row
    getcontext().prec = 60
    x = Decimal(pole * tau)  # the float x the code uses, exactly
    c = [math.comb(size, i + 1) for i in range(size)]
    augmented = [[Decimal(0)] * (size + 2) for _ in range(size + 2)]
    for i in range(size):
        augmented[i][0] -= c[i] * x
        if i + 1 < size:
            augmented[i][i + 1] = x
        augmented[i][size] = c[i] * x
    augmented[row][size + 1] = Decimal(gain) * Decimal(tau)
    e = _decimal_expm(augmented)
    d = pole ** np.arange(size)
    phi, gamma_y, gamma_w = (np.asarray(a) for a in ZOH(size, pole, tau, row, gain))
    _assert_close(phi / d[:, None] * d[None, :], e[:size, :size])
    _assert_close(gamma_y / d, e[:size, size])
    _assert_close(gamma_w / d * d[row], e[:size, size + 1])


@HYPOTHESIS
# y and w without subnormal values: XLA:CPU flushes them to zero, NumPy does not.
@given(st.integers(1, 6), st.floats(0.1, 1e5), normal_floats(-3.0, 3.0), normal_floats(-3.0, 3.0))
def test_a_held_input_leads_to_the_continuous_equilibrium(size, pole, y, w):
    """Phi z* + gamma_y y + gamma_w w = z* where M z* + l y + b w = 0: with w in the last
    row, z_0* = y + e, z_(i+1)* = l_i e, e = w / l_(m-1). The sampled observer settles where
    the continuous one does."""
    l = np.asarray(pole_gains(size, pole))
    e = w / l[-1]
    equilibrium = np.concatenate([[y + e], l[:-1] * e])
    after = np.asarray(zoh_step(ZOH(size, pole, 1e-3, size - 1), equilibrium, y, w))
    d = pole ** np.arange(size)
    _assert_close(after / d, equilibrium / d)


def test_jit_vmap_and_grad_on_both_sides_of_the_series():
    tau = 1e-3
    below, above = 0.5 * SERIES_BELOW / tau, 2.0 * SERIES_BELOW / tau
    for pole in (below, above):
        d = pole ** np.arange(4)
        jitted, eager = ZOH(4, pole, tau, 2), zoh(4, pole, tau, 2)
        _assert_close(
            np.asarray(jitted.phi) / d[:, None] * d[None, :],
            np.asarray(eager.phi) / d[:, None] * d[None, :],
        )
        _assert_close(np.asarray(jitted.gamma_y) / d, np.asarray(eager.gamma_y) / d)

    def loss(pole):
        # In the coordinates z_i / p^i, where the terms are of order one.
        form = zoh(4, pole, tau, 2)
        d = pole ** jnp.arange(4)
        return jnp.sum(zoh_step(form, d, 1.0, 0.5 * d[2]) / d)

    grad, loss = jax.jit(jax.grad(loss)), jax.jit(loss)
    for pole in (below, above, SERIES_BELOW / tau):
        g = float(grad(pole))
        h = 1e-5 * pole
        fd = (loss(pole + h) - loss(pole - h)) / (2 * h)
        assert g == pytest.approx(float(fd), rel=1e-6)
    poles = jnp.array([below, above])
    batched = jax.jit(jax.vmap(lambda p: zoh(3, p, tau, 1).gamma_y))(poles)
    for row, p in zip(batched, poles, strict=True):
        d = float(p) ** np.arange(3)
        _assert_close(np.asarray(row) / d, np.asarray(ZOH(3, float(p), tau, 1).gamma_y) / d)
