"""The high-gain observer (``smcjax.estimators.high_gain``): Khalil's gains alpha_i / eps^i
from (s + omega)^r, exact on a trajectory its model matches (continuous), the sampled form's
error only the sample-and-hold's (first order in tau), and bad sizes refused in one line."""

import math

import jax
import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import given, settings
from hypothesis import strategies as st
from observer_helpers import sampling_orders

from smcjax._spec.errors import ConfigError
from smcjax.estimators import (
    HighGainParams,
    high_gain_pole,
    high_gain_rate,
    high_gain_step,
    high_gain_zoh,
    zoh,
    zoh_step,
)

HYPOTHESIS = settings(max_examples=25, deadline=None, database=None)
rate = jax.jit(high_gain_rate)


@HYPOTHESIS
@given(st.integers(1, 5), st.floats(1e-3, 1.0), st.floats(0.1, 10.0))
def test_the_gains_are_khalils_alpha_over_eps_powers(r, eps, omega):
    params = HighGainParams(eps=eps, omega=omega)
    alpha = np.poly([-omega] * r)[1:]  # s^r + alpha_1 s^(r-1) + ... + alpha_r = (s + omega)^r
    injection = np.asarray(rate(np.zeros(r), 1.0, params))  # l (y - z_0) with y - z_0 = 1
    expected = alpha / eps ** np.arange(1, r + 1)
    np.testing.assert_allclose(injection, expected, rtol=1e-12)
    assert high_gain_pole(params) == pytest.approx(omega / eps)
    assert [math.comb(r, i) * omega**i for i in range(1, r + 1)] == pytest.approx(alpha)


@HYPOTHESIS
@given(st.integers(1, 5), st.data(), normal_floats(-2.0, 2.0), st.floats(1e-3, 1.0))
def test_exact_on_a_trajectory_its_model_matches(r, data, t, eps):
    """y a polynomial of degree <= r and phi0 = y^(r): started on y, ..., y^(r-1), the
    observer's rate is the true derivatives' (e = 0)."""
    coefficients = data.draw(st.lists(normal_floats(-5, 5), min_size=1, max_size=r + 1))
    p = np.polynomial.Polynomial(coefficients)
    truth = np.array([p.deriv(i)(t) if i else p(t) for i in range(r + 1)])
    got = rate(truth[:r], truth[0], HighGainParams(eps=eps), truth[r])
    np.testing.assert_array_equal(got, truth[1:])


def test_the_step_is_the_linear_observers_hold():
    params, tau = HighGainParams(eps=0.02, omega=2.0), 1e-3
    z = np.array([0.3, -1.0, 2.0])
    form = zoh(3, 100.0, tau, 2)
    np.testing.assert_array_equal(high_gain_zoh(params, 3, tau).phi, form.phi)
    np.testing.assert_allclose(
        high_gain_step(z, 0.5, params, tau, 1.5), zoh_step(form, z, 0.5, 1.5), rtol=1e-15
    )


@pytest.mark.parametrize("r", [2, 3])
def test_with_an_exact_model_the_sampled_error_is_the_holds(r):
    """y = sin t with phi0 = y^(r): the continuous observer's error vanishes, so the sampled
    one's is the sample-and-hold's, of order tau or better in every state (measured: about
    5e-5 at tau = 1e-4 in y)."""
    params = HighGainParams(eps=0.01)

    def signals(t):
        truths = [np.sin(t), np.cos(t), -np.sin(t), -np.cos(t)]
        return np.sin(t), truths[r], truths

    orders, errors = sampling_orders(
        lambda tau: high_gain_zoh(params, r, tau), signals, r, [4e-4, 2e-4, 1e-4]
    )
    assert np.all(orders > 0.9), (orders, errors)
    assert errors[-1, 0] < 1e-4  # y within tau


@HYPOTHESIS
@given(st.integers(0, 9).filter(lambda m: not 1 <= m <= 5))
def test_a_state_of_a_size_outside_1_to_5_is_refused(size):
    params = HighGainParams(eps=0.1)
    for call in (
        lambda: high_gain_rate(np.zeros(size), 0.0, params),
        lambda: high_gain_step(np.zeros(size), 0.0, params, 1e-3),
    ):
        with pytest.raises(ConfigError, match=r"^high-gain observer state size .* must be one of"):
            call()
    with pytest.raises(ConfigError, match=r"^relative degree must be one of 1, 2, 3, 4, 5, got"):
        high_gain_zoh(params, size, 1e-3)
