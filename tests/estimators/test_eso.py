"""The linear extended state observer (``smcjax.estimators.eso``): Gao's bandwidth gains
C(r+1, i) omega_o^i, exact on a plant y^(r) = f + b0 u with a constant f (continuous), the
disturbance estimate settling at -b0 u for a held output and input, the sampled form's error
only the sample-and-hold's, and bad sizes refused in one line."""

import math

import jax
import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import given, settings
from hypothesis import strategies as st
from observer_helpers import run_sampled, sampling_orders

from smcjax._spec.errors import ConfigError
from smcjax.estimators import EsoParams, eso_disturbance, eso_rate, eso_step, eso_zoh

HYPOTHESIS = settings(max_examples=25, deadline=None, database=None)
rate = jax.jit(eso_rate)


@HYPOTHESIS
# b0 normal: XLA:CPU flushes subnormal products to 0, where NumPy keeps them.
@given(st.integers(1, 5), st.floats(0.1, 1e3), st.floats(-5.0, 5.0, allow_subnormal=False))
def test_the_gains_are_gaos_bandwidth_parameterisation(r, omega_o, b0):
    params = EsoParams(omega_o=omega_o, b0=b0)
    injection = np.asarray(rate(np.zeros(r + 1), 1.0, 0.0, params))
    expected = [math.comb(r + 1, i) * omega_o**i for i in range(1, r + 2)]
    np.testing.assert_allclose(injection, expected, rtol=1e-12)
    # u enters the rate of y^(r-1)'s estimate, times b0.
    channel = np.asarray(rate(np.zeros(r + 1), 0.0, 1.0, params))
    np.testing.assert_array_equal(channel, b0 * np.eye(r + 1)[r - 1])


@HYPOTHESIS
@given(
    st.integers(1, 5),
    st.data(),
    normal_floats(-2.0, 2.0),
    st.floats(1.0, 100.0),
    normal_floats(-3.0, 3.0),
    st.floats(0.5, 3.0),
)
def test_exact_on_a_plant_with_a_constant_disturbance(r, data, t, omega_o, u, b0):
    """y a polynomial of degree <= r, so y^(r) = f + b0 u with f = y^(r) - b0 u constant for a
    constant u: started on (y, ..., y^(r-1), f) the ESO's rate is the truth's."""
    coefficients = data.draw(st.lists(normal_floats(-5, 5), min_size=1, max_size=r + 1))
    p = np.polynomial.Polynomial(coefficients)
    derivatives = [p.deriv(i)(t) if i else p(t) for i in range(r + 1)]
    f = derivatives[r] - b0 * u
    z = np.array([*derivatives[:r], f])
    got = np.asarray(rate(z, derivatives[0], u, EsoParams(omega_o=omega_o, b0=b0)))
    np.testing.assert_allclose(got, [*derivatives[1:], 0.0], rtol=1e-15, atol=1e-12 * abs(f))
    assert eso_disturbance(z) == f


def test_held_output_and_input_leave_the_disturbance_estimate_at_minus_b0_u():
    """y constant with u held: for y^(r) = 0 the disturbance must cancel the input."""
    params, tau, y, u = EsoParams(omega_o=40.0, b0=2.5), 1e-3, 0.7, -1.2
    n = 2000  # 2 s, e^(-80) of the initial error (times a polynomial of p t)
    z = np.asarray(
        run_sampled(eso_zoh(params, 2, tau), np.full(n, y), np.full(n, u), np.zeros(3))
    )[-1]
    np.testing.assert_allclose(z, [y, 0.0, -params.b0 * u], atol=1e-12)
    np.testing.assert_allclose(eso_step(z, y, u, params, tau), z, atol=1e-12)  # and stays there


@pytest.mark.parametrize("r", [1, 2])
def test_with_a_constant_disturbance_the_sampled_error_is_the_holds(r):
    """y = sin t, f = 0.5, u = (y^(r) - f)/b0: the continuous ESO's error vanishes, so the
    sampled one's is the sample-and-hold's, of order tau or better in every state."""
    params, f = EsoParams(omega_o=100.0, b0=2.0), 0.5

    def signals(t):
        derivatives = [np.sin(t), np.cos(t), -np.sin(t)]
        u = (derivatives[r] - f) / params.b0
        return np.sin(t), u, [*derivatives[:r], np.full(t.shape, f)]

    orders, errors = sampling_orders(
        lambda tau: eso_zoh(params, r, tau), signals, r + 1, [4e-4, 2e-4, 1e-4]
    )
    assert np.all(orders > 0.9), (orders, errors)


@HYPOTHESIS
@given(st.integers(0, 9).filter(lambda m: not 2 <= m <= 6))
def test_a_state_of_a_size_outside_2_to_6_is_refused(size):
    params = EsoParams(omega_o=10.0)
    for call in (
        lambda: eso_rate(np.zeros(size), 0.0, 0.0, params),
        lambda: eso_step(np.zeros(size), 0.0, 0.0, params, 1e-3),
    ):
        with pytest.raises(ConfigError, match=r"^ESO state size .* must be one of 2, 3, 4, 5, 6"):
            call()
