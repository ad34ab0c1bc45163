"""Levant's differentiator (``smcjax.estimators.levant``): the gains are Levant's recursive
form, the continuous rate and the sampled step are exact on polynomials of degree <= order,
the sampled step has the continuous form's accuracy law L tau^(n+1-i) on a smooth signal, the
functions jit, vmap and differentiate (finite at e = 0), and bad orders and shapes are refused
in one line (hypothesis families)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from smcjax._spec.errors import ConfigError
from smcjax._spec.estimators import LEVANT_LAMBDAS, levant_gains
from smcjax.estimators import differentiate, levant_rate, levant_step, signed_power

HYPOTHESIS = settings(max_examples=25, deadline=None, database=None)
ORDERS = st.integers(1, 5)

rate = jax.jit(levant_rate, static_argnames="order")
step = jax.jit(levant_step, static_argnames="order")


def _derivatives(coefficients, t, count):
    """P(t), P'(t), ..., P^(count-1)(t) of the polynomial with these coefficients (low first)."""
    p = np.polynomial.Polynomial(coefficients)
    return np.array([p.deriv(i)(t) if i else p(t) for i in range(count)])


def test_the_coefficients_are_levants():
    assert LEVANT_LAMBDAS == (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)
    # The non-recursive gains Levant tabulates (2005) for n = 2 and 3, to his 3 digits.
    np.testing.assert_allclose(levant_gains(2), (2.0, 2.12, 1.1), atol=5e-3)
    np.testing.assert_allclose(levant_gains(3), (3.0, 4.16, 3.06, 1.1), atol=5e-3)
    assert all(levant_gains(n)[-1] == 1.1 for n in range(1, 6))


def _recursive_rate(z, y, L, n):
    """Levant's (2003) recursive form, written out: v_(-1) = y,
    v_i = -lambda_(n-i) L^(1/(n-i+1)) [z_i - v_(i-1)]^((n-i)/(n-i+1)) + z_(i+1),
    z_n' = -lambda_0 L sign(z_n - v_(n-1))."""
    v, rates = y, []
    for i in range(n):
        d = z[i] - v
        p = (n - i) / (n - i + 1)
        v = -LEVANT_LAMBDAS[n - i] * L ** (1 / (n - i + 1)) * abs(d) ** p * np.sign(d) + z[i + 1]
        rates.append(v)
    rates.append(-LEVANT_LAMBDAS[0] * L * np.sign(z[n] - v))
    return np.array(rates)


@HYPOTHESIS
@given(
    ORDERS,
    st.lists(st.floats(-10.0, 10.0), min_size=6, max_size=6),
    st.floats(0.01, 10.0) | st.floats(-10.0, -0.01),
    st.floats(0.1, 1000.0),
)
def test_the_non_recursive_rate_is_levants_recursive_form(order, values, error, L):
    z = np.array(values[: order + 1])
    y = z[0] - error
    np.testing.assert_allclose(
        rate(z, y, L, order=order), _recursive_rate(z, y, L, order), rtol=1e-9, atol=1e-9
    )


@HYPOTHESIS
@given(
    ORDERS,
    st.data(),
    normal_floats(-3.0, 3.0),
    st.floats(0.1, 1000.0),
)
def test_on_a_polynomial_of_degree_at_most_order_the_true_derivatives_are_a_solution(
    order, data, t, L
):
    """Started on y, y', ..., y^(n), e = 0: the rate is the true derivatives' rate (y^(n+1)
    = 0), so the continuous differentiator stays exact."""
    degree = data.draw(st.integers(0, order))
    coefficients = data.draw(
        st.lists(normal_floats(-5, 5), min_size=degree + 1, max_size=degree + 1)
    )
    truth = _derivatives(coefficients, t, order + 2)
    got = rate(truth[:-1], truth[0], L, order=order)
    np.testing.assert_array_equal(got, truth[1:])


@HYPOTHESIS
@given(
    ORDERS,
    st.data(),
    st.floats(-3.0, 3.0),
    st.floats(1e-5, 0.1),
    st.floats(0.1, 1000.0),
)
def test_the_sampled_step_is_exact_on_a_polynomial_of_degree_at_most_order(order, data, t, tau, L):
    """The Taylor terms: from the true derivatives at t_k the step gives those at t_k + tau,
    to rounding (the plain Euler step is exact only on lines)."""
    degree = data.draw(st.integers(0, order))
    coefficients = data.draw(
        st.lists(normal_floats(-5, 5), min_size=degree + 1, max_size=degree + 1)
    )
    now = _derivatives(coefficients, t, order + 1)
    later = _derivatives(coefficients, t + tau, order + 1)
    got = np.asarray(step(now, now[0], L, order=order, tau=tau))
    # Rounding: a few ulps of the largest terms, bounded by the polynomial with |coefficients|.
    scale = _derivatives(np.abs(coefficients), abs(t) + tau, order + 1)
    np.testing.assert_array_less(np.abs(got - later), 1e-14 * (1.0 + scale))


def test_the_sampled_accuracy_is_the_continuous_forms():
    """Livne and Levant (2014): without noise the sampled differentiator of order n has
    |z_i - y^(i)| ~ L tau^(n+1-i), the continuous form's accuracy law. Order 2 on
    sin 2t + 0.5 cos t (|y'''| <= 8.5 < L = 30), the same 4000 samples at three periods: the
    observed orders are 3, 2, 1 (measured 3.01, 2.01, 1.01; the plain explicit Euler step
    gives 3.00, 1.10, 1.00: without the Taylor term its y' is only first order)."""
    N, L = 4000, 30.0
    taus = np.array([4e-3, 2e-3, 1e-3])
    errors = []
    for tau in taus:
        t = np.arange(N) * tau
        y = np.sin(2 * t) + 0.5 * np.cos(t)
        truth = np.stack(
            [y, 2 * np.cos(2 * t) - 0.5 * np.sin(t), -4 * np.sin(2 * t) - 0.5 * np.cos(t)], 1
        )
        z = np.asarray(differentiate(y, tau, order=2, L=L))
        late = t > 2.0  # after the transient (it ends within 1 s at L = 30)
        errors.append(np.abs(z[late] - truth[late]).max(axis=0))
    slopes = np.polyfit(np.log(taus), np.log(np.array(errors)), 1)[0]
    np.testing.assert_allclose(slopes, [3.0, 2.0, 1.0], atol=0.3)
    assert np.all(np.array(errors)[:, 1] < 10 * L * taus**2)


def test_signed_power_and_its_gradient():
    for p in (0.0, 1 / 3, 0.5, 2 / 3, 5 / 6):
        assert float(signed_power(0.0, p)) == 0.0
        assert float(jax.grad(signed_power)(0.0, p)) == 0.0
        for e in (-2.5, 0.3):
            assert float(signed_power(e, p)) == pytest.approx(abs(e) ** p * math.copysign(1, e))
            if p:
                assert float(jax.grad(signed_power)(e, p)) == pytest.approx(p * abs(e) ** (p - 1))


@pytest.mark.parametrize("order", [1, 3, 5])
def test_jit_vmap_and_grad(order):
    rng = np.random.default_rng(order)
    zs, ys = rng.normal(size=(7, order + 1)), rng.normal(size=7)
    L, tau = 20.0, 1e-3
    batched = jax.vmap(lambda z, y: levant_step(z, y, L, order, tau))(zs, ys)
    one_by_one = np.stack([levant_step(z, y, L, order, tau) for z, y in zip(zs, ys, strict=True)])
    np.testing.assert_allclose(batched, one_by_one, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(
        step(zs[0], ys[0], L, order=order, tau=tau), one_by_one[0], rtol=1e-15, atol=1e-15
    )
    np.testing.assert_allclose(
        jax.vmap(lambda z, y: levant_rate(z, y, L, order))(zs, ys),
        np.stack([levant_rate(z, y, L, order) for z, y in zip(zs, ys, strict=True)]),
        rtol=1e-15,
        atol=1e-15,
    )

    # Gradients, at e = 0 too (where the powers' slopes are unbounded): finite everywhere.
    def loss(z, y, L, tau):
        return jnp.sum(levant_step(z, y, L, order, tau) ** 2) + jnp.sum(
            levant_rate(z, y, L, order) ** 2
        )

    for y in (ys[0], zs[0, 0]):
        grads = jax.grad(loss, argnums=(0, 1, 2, 3))(zs[0], y, L, tau)
        assert all(np.all(np.isfinite(g)) for g in grads)
    # Away from e = 0 the gradient in L is the finite difference's.
    h = 1e-6
    fd = (loss(zs[0], ys[0], L + h, tau) - loss(zs[0], ys[0], L - h, tau)) / (2 * h)
    assert float(jax.grad(loss, argnums=2)(zs[0], ys[0], L, tau)) == pytest.approx(
        float(fd), rel=1e-6
    )


_NOT_AN_ORDER = (
    st.integers(max_value=0)
    | st.integers(min_value=6)
    | st.booleans()
    | st.floats(allow_nan=True)
    | st.text(max_size=3)
    | st.none()
)


@HYPOTHESIS
@given(_NOT_AN_ORDER)
def test_an_order_outside_1_to_5_is_refused_in_one_line(order):
    for call in (
        lambda: levant_rate(np.zeros(3), 0.0, 1.0, order),
        lambda: levant_step(np.zeros(3), 0.0, 1.0, order, 1e-3),
        lambda: levant_gains(order),
    ):
        with pytest.raises(ConfigError, match=r"^order must be one of 1, 2, 3, 4, 5, got") as e:
            call()
        assert "\n" not in str(e.value)


@HYPOTHESIS
@given(ORDERS, st.integers(0, 8), st.booleans())
def test_a_state_of_the_wrong_size_is_refused_in_one_line(order, size, two_d):
    assume(two_d or size != order + 1)
    z = np.zeros((size, 1) if two_d else size)
    with pytest.raises(ConfigError, match=rf"^z must have shape \({order + 1},\) for order"):
        levant_step(z, 0.0, 1.0, order, 1e-3)
