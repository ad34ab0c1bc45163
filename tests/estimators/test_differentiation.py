"""``sj.differentiate``: issue 23's done-when case (sin 2t + 0.5 cos t at dt = 1e-4, order 2,
L = 30: f' within 1e-3 without noise, its worst error growing as about eps^(2/3) under
uniform noise of amplitude eps), the rows are the sampled step's, one compilation per order
and length, jit / vmap / grad through it, and the refusals of bad arguments (hypothesis
families)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._spec.errors import ConfigError
from smcjax.estimators import differentiate, levant_step
from smcjax.estimators.differentiation import _levant_scan

HYPOTHESIS = settings(max_examples=20, deadline=None, database=None)
DT = 1e-4
T = np.arange(0.0, 10.0, DT)  # 10^5 samples
F = np.sin(2 * T) + 0.5 * np.cos(T)
F_PRIME = 2 * np.cos(2 * T) - 0.5 * np.sin(T)
LATE = T > 1.0


def _worst_rate_error(y):
    z = np.asarray(sj.differentiate(y, DT, order=2, L=30.0))
    assert z.shape == (T.size, 3)
    return float(np.abs(z[LATE, 1] - F_PRIME[LATE]).max())


def test_the_issues_case_without_noise():
    # Measured 1.6e-6 (a plain explicit-Euler Levant differentiator: 2.2e-4).
    assert _worst_rate_error(F) < 1e-3


def test_the_issues_case_under_noise_grows_as_eps_to_the_two_thirds():
    """Levant's accuracy law for y' of an order-2 differentiator: ~ L^(1/3) eps^(2/3).
    Measured with this seed: 5.2e-3, 2.1e-2, 9.0e-2 at eps = 1e-4, 1e-3, 1e-2, slope 0.62."""
    rng = np.random.default_rng(0)
    amplitudes = np.array([1e-4, 1e-3, 1e-2])
    errors = np.array([_worst_rate_error(F + rng.uniform(-a, a, T.size)) for a in amplitudes])
    assert np.all(np.diff(errors) > 0), errors
    slope = np.polyfit(np.log(amplitudes), np.log(errors), 1)[0]
    assert 0.5 <= slope <= 0.85, (slope, errors)


def test_the_rows_are_the_sampled_steps_from_y0_and_zeros():
    y = np.cos(np.linspace(0.0, 1.0, 40)) + 0.1
    z = np.asarray(differentiate(y, 0.025, order=3, L=5.0))
    expected = [np.array([y[0], 0.0, 0.0, 0.0])]
    for y_k in y[:-1]:
        expected.append(np.asarray(levant_step(expected[-1], y_k, 5.0, 3, 0.025)))
    np.testing.assert_allclose(z, np.stack(expected), rtol=1e-14, atol=1e-14)


def test_sj_differentiate_is_the_estimators():
    assert sj.differentiate is differentiate
    assert "differentiate" in dir(sj)


def test_compiled_once_per_order_and_length():
    y = np.sin(np.linspace(0.0, 3.0, 123))
    differentiate(y, 0.01, order=4, L=2.0)
    before = _levant_scan._cache_size()
    differentiate(2.0 * y, 0.02, order=4, L=7.5)  # other values, dt and L: no new program
    differentiate(list(y), 0.5, order=4, L=1)
    assert _levant_scan._cache_size() == before
    differentiate(y, 0.01, order=3, L=2.0)
    assert _levant_scan._cache_size() == before + 1


def test_jit_vmap_and_grad_through_it():
    y = jnp.sin(jnp.linspace(0.0, 2.0, 200))
    direct = differentiate(y, 0.01, order=2, L=3.0)
    np.testing.assert_allclose(
        jax.jit(lambda y, dt, L: differentiate(y, dt, order=2, L=L))(y, 0.01, 3.0),
        direct,
        rtol=1e-15,
        atol=1e-15,
    )
    Ls = jnp.array([1.0, 3.0, 10.0])
    batched = jax.vmap(lambda L: differentiate(y, 0.01, order=2, L=L))(Ls)
    for row, L in zip(batched, Ls, strict=True):
        np.testing.assert_allclose(row, differentiate(y, 0.01, order=2, L=float(L)), rtol=1e-14)

    def loss(y, L):
        return jnp.sum(differentiate(y, 0.01, order=2, L=L)[-50:, 1] ** 2)

    dy, dL = jax.grad(loss, argnums=(0, 1))(y, 3.0)
    assert dy.shape == y.shape and np.all(np.isfinite(dy)) and np.isfinite(float(dL))


# ----------------------------------------------------------------- bad arguments (hypothesis)

_GOOD = {"order": 2, "L": 30.0}
_Y = np.linspace(0.0, 1.0, 20)


def _refused(pattern, *args, **kwargs):
    with pytest.raises(ConfigError, match=pattern) as err:
        differentiate(*args, **kwargs)
    assert "\n" not in str(err.value)
    return str(err.value)


_NOT_POSITIVE = (
    st.floats(max_value=0.0)
    | st.sampled_from([float("nan"), float("inf"), -float("inf")])
    | st.booleans()
    | st.text(max_size=4)
    | st.none()
)


@HYPOTHESIS
@given(_NOT_POSITIVE)
def test_a_bad_L_is_refused(L):
    _refused(r"^L must be a finite number > 0, got", _Y, 0.1, order=2, L=L)


@HYPOTHESIS
@given(_NOT_POSITIVE)
def test_a_bad_dt_is_refused(dt):
    _refused(r"^dt must be a finite number > 0, got", _Y, dt, **_GOOD)


@HYPOTHESIS
@given(
    st.integers(max_value=0) | st.integers(min_value=6) | st.floats() | st.booleans() | st.text()
)
def test_an_order_outside_1_to_5_is_refused(order):
    _refused(r"^order must be one of 1, 2, 3, 4, 5, got", _Y, 0.1, order=order, L=1.0)


@HYPOTHESIS
@given(st.integers(0, 1) | st.just(-1))
def test_a_signal_too_short_or_not_1d_is_refused(length):
    y = np.zeros((4, 5)) if length < 0 else np.zeros(length)
    _refused(r"^y must be a 1-D array of at least 2 samples, got shape", y, 0.1, **_GOOD)


@HYPOTHESIS
@given(
    st.integers(2, 50),
    st.data(),
    st.sampled_from([float("nan"), float("inf"), -float("inf")]),
)
def test_a_non_finite_sample_is_refused_naming_it(length, data, bad):
    index = data.draw(st.integers(0, length - 1))
    y = np.zeros(length)
    y[index] = bad
    message = _refused(r"^y must be finite: sample \d+ is", y, 0.1, **_GOOD)
    assert f"sample {index} is" in message


@HYPOTHESIS
@given(st.text(min_size=1, max_size=12).filter(lambda m: m != "levant"))
def test_an_unknown_method_is_refused_naming_the_valid_ones(method):
    message = _refused(
        r"^unknown differentiation method .*; valid: levant$", _Y, 0.1, **_GOOD, method=method
    )
    assert repr(method) in message


@HYPOTHESIS
@given(
    st.from_regex(r"[a-z_][a-z0-9_]{0,10}", fullmatch=True).filter(
        lambda k: k not in ("order", "L", "method", "y", "dt")
    )
)
def test_an_unknown_keyword_is_refused_naming_the_valid_ones(keyword):
    _refused(
        rf"^differentiate: unknown keyword '{keyword}'; valid: order, L, method$",
        _Y,
        0.1,
        **_GOOD,
        **{keyword: 1.0},
    )


def test_not_a_signal_is_refused():
    _refused(r"^y must be a 1-D array of numbers", [[1.0], [2.0, 3.0]], 0.1, **_GOOD)
    _refused(r"^y must be a 1-D array of numbers", ["a", "b"], 0.1, **_GOOD)
    _refused(r"^dt must be a single number", _Y, np.array([0.1, 0.2]), **_GOOD)
