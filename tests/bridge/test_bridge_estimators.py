"""The NumPy twin of the estimators (``smcjax.bridge.estimators``) equals the JAX ones to
1e-12 on the same inputs: Levant's rate and sampled step, whole sampled runs of the
differentiator, the high-gain observer and the ESO, and their exact hold matrices; it
refuses what they refuse, in the same line."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import smcjax.bridge.estimators as nb
import smcjax.estimators as je
from smcjax._spec.errors import ConfigError

HYPOTHESIS = settings(max_examples=30, deadline=None, database=None)
RTOL = 1e-12

jax_step = jax.jit(je.levant_step, static_argnames="order")
jax_rate = jax.jit(je.levant_rate, static_argnames="order")
jax_zoh = jax.jit(je.zoh, static_argnums=(0, 3))


def _close(got, want, scale):
    got, want = np.asarray(got), np.asarray(want)
    assert np.abs(got - want).max() <= RTOL * scale, (got, want, scale)


@HYPOTHESIS
@given(
    st.integers(1, 5),
    st.lists(normal_floats(-100.0, 100.0), min_size=6, max_size=6),
    normal_floats(-100.0, 100.0),
    st.floats(0.01, 1e4),
    st.floats(1e-5, 0.1),
)
def test_levants_rate_and_step_equal_the_jax_ones(order, values, y, L, tau):
    z = np.array(values[: order + 1])
    rate = nb.levant_rate(z, y, L, order)
    np.testing.assert_allclose(rate, jax_rate(z, y, L, order=order), rtol=RTOL, atol=0)
    # The step's terms: z_i, the Taylor terms and tau times the injection (z's rate minus the
    # chain); the difference is a few of their ulps.
    injection = np.abs(np.concatenate([z[1:], [0.0]]) - rate)
    scale = max(np.abs(z).max(), tau * injection.max(), abs(y))
    _close(nb.levant_step(z, y, L, order, tau), jax_step(z, y, L, order=order, tau=tau), scale)


@pytest.mark.parametrize("order", [2, 5])
def test_a_whole_differentiator_run_equals_sj_differentiate(order):
    """5000 samples of a noisy signal: the bridge's loop, step by step, against the scan."""
    rng = np.random.default_rng(order)
    dt = 1e-3
    t = np.arange(5000) * dt
    y = np.sin(2 * t) + 0.5 * np.cos(t) + rng.uniform(-1e-3, 1e-3, t.size)
    expected = np.asarray(je.differentiate(y, dt, order=order, L=30.0))
    z = np.zeros(order + 1)
    z[0] = y[0]
    rows = [z]
    for y_k in y[:-1]:
        z = nb.levant_step(z, y_k, 30.0, order, dt)
        rows.append(z)
    got = np.stack(rows)
    for i in range(order + 1):
        _close(got[:, i], expected[:, i], np.abs(expected[:, i]).max())


@HYPOTHESIS
@given(
    st.integers(1, 6),
    st.floats(1e-4, 300.0),
    st.floats(1e-4, 1e-2),
    st.floats(0.1, 5.0),
    st.data(),
)
def test_the_hold_matrices_equal_the_jax_ones(size, x, tau, gain, data):
    """Compared in the coordinates z_i / p^i, where the entries are of order one, for p tau
    up to 300 (the hold then keeps e^-300 of the state: far past any observer one would run;
    beyond ~600 XLA flushes the smallest raw entries, p^-(m-1) e^-(p tau), to 0)."""
    row = data.draw(st.integers(0, size - 1))
    pole = x / tau
    d = pole ** np.arange(size)
    ours, theirs = nb.zoh(size, pole, tau, row, gain), jax_zoh(size, pole, tau, row, gain)
    for a, b, scaled in zip(
        ours,
        theirs,
        (lambda m: m / d[:, None] * d[None, :], lambda v: v / d, lambda v: v / d * d[row]),
        strict=True,
    ):
        want = scaled(np.asarray(b))
        _close(scaled(a), want, np.abs(want).max())


def _jax_run(form, y, w, z0):
    def sample(z, inputs):
        return je.zoh_step(form, z, inputs[0], inputs[1]), z

    return np.asarray(jax.lax.scan(sample, jnp.asarray(z0), (jnp.asarray(y), jnp.asarray(w)))[1])


def _numpy_run(step, y, w, z0):
    z, rows = np.asarray(z0, dtype=float), []
    for y_k, w_k in zip(y, w, strict=True):
        rows.append(z)
        z = step(z, y_k, w_k)
    return np.stack(rows)


def test_a_whole_high_gain_run_equals_the_jax_one():
    params, tau, r = je.HighGainParams(eps=0.01, omega=2.0), 1e-3, 3
    t = np.arange(2000) * tau
    y, phi0 = np.sin(t) + 0.3, -np.cos(t)
    expected = _jax_run(je.high_gain_zoh(params, r, tau), y, phi0, np.zeros(r))
    got = _numpy_run(
        lambda z, y_k, w_k: nb.high_gain_step(z, y_k, params, tau, w_k), y, phi0, np.zeros(r)
    )
    for i in range(r):
        _close(got[:, i], expected[:, i], np.abs(expected[:, i]).max())
    np.testing.assert_allclose(
        nb.high_gain_rate(expected[-1], y[-1], params, phi0[-1]),
        je.high_gain_rate(expected[-1], y[-1], params, phi0[-1]),
        rtol=RTOL,
    )


def test_a_whole_eso_run_equals_the_jax_one():
    params, tau, r = je.EsoParams(omega_o=40.0, b0=2.5), 1e-3, 2
    t = np.arange(2000) * tau
    y, u = np.sin(t), np.cos(3 * t)
    expected = _jax_run(je.eso_zoh(params, r, tau), y, u, np.zeros(r + 1))
    got = _numpy_run(
        lambda z, y_k, u_k: nb.eso_step(z, y_k, u_k, params, tau), y, u, np.zeros(r + 1)
    )
    for i in range(r + 1):
        _close(got[:, i], expected[:, i], np.abs(expected[:, i]).max())
    assert nb.eso_disturbance(got[-1]) == got[-1, -1]
    np.testing.assert_allclose(
        nb.eso_rate(expected[-1], y[-1], u[-1], params),
        je.eso_rate(expected[-1], y[-1], u[-1], params),
        rtol=RTOL,
    )


_NOT_AN_ORDER = (
    st.integers(max_value=0) | st.integers(min_value=6) | st.booleans() | st.floats() | st.none()
)


def _same_refusal(numpy_call, jax_call):
    with pytest.raises(ConfigError) as ours:
        numpy_call()
    with pytest.raises(ConfigError) as theirs:
        jax_call()
    assert str(ours.value) == str(theirs.value) and "\n" not in str(ours.value)


@HYPOTHESIS
@given(_NOT_AN_ORDER)
def test_an_order_outside_1_to_5_is_refused_as_in_jax(order):
    _same_refusal(
        lambda: nb.levant_step(np.zeros(3), 0.0, 1.0, order, 1e-3),
        lambda: je.levant_step(np.zeros(3), 0.0, 1.0, order, 1e-3),
    )
    _same_refusal(
        lambda: nb.high_gain_zoh(je.HighGainParams(eps=0.1), order, 1e-3),
        lambda: je.high_gain_zoh(je.HighGainParams(eps=0.1), order, 1e-3),
    )


@HYPOTHESIS
@given(st.integers(1, 5), st.integers(0, 9))
def test_a_state_of_the_wrong_size_is_refused_as_in_jax(order, size):
    assume(size != order + 1)
    _same_refusal(
        lambda: nb.levant_step(np.zeros(size), 0.0, 1.0, order, 1e-3),
        lambda: je.levant_step(np.zeros(size), 0.0, 1.0, order, 1e-3),
    )
    if not 2 <= size <= 6:
        params = je.EsoParams(omega_o=10.0)
        _same_refusal(
            lambda: nb.eso_step(np.zeros(size), 0.0, 0.0, params, 1e-3),
            lambda: je.eso_step(np.zeros(size), 0.0, 0.0, params, 1e-3),
        )
