"""The describing functions (docs/derivations.md, "Chattering prediction"): each closed form
equals the first harmonic integrated numerically, python-control's ``describing_function``
agrees on the static ones, and the tabulated boundary-layer forms follow their asymptotes."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smcjax._chattering import describing as df
from smcjax._spec.errors import ConfigError

SWITCH = {
    "sign": lambda s, phi: np.sign(s),
    "sat": lambda s, phi: np.clip(s / phi, -1.0, 1.0),
    "tanh": lambda s, phi: np.tanh(s / phi),
}
amplitudes = st.floats(1e-4, 1e3)
layers = st.floats(1e-3, 1.0)


def test_the_relay_is_4_over_pi_a():
    A = np.geomspace(1e-6, 1e6, 13)
    np.testing.assert_allclose(df.sign(A), 4.0 / (np.pi * A), rtol=1e-15)
    np.testing.assert_allclose(
        df.first_harmonic(lambda s, ds: np.sign(s), A).real, 4.0 / (np.pi * A), rtol=1e-12
    )


@given(A=amplitudes, phi=layers)
@settings(max_examples=60, deadline=None)
def test_sat_closed_form_is_the_first_harmonic(A, phi):
    numeric = df.first_harmonic(lambda s, ds: SWITCH["sat"](s, phi), A, nodes=512)
    assert abs(numeric.imag) < 1e-12 * abs(numeric.real)
    assert df.sat(A, phi) == pytest.approx(numeric.real, rel=2e-5)


@given(A=amplitudes, phi=layers, alpha=st.sampled_from([0.5, 1.5]))
@settings(max_examples=60, deadline=None)
def test_power_rate_term(A, phi, alpha):
    """|s|^alpha sw(s): the sign's Gamma-function form (1.1128 A^(-1/2) at alpha = 1/2) and
    the tabulated sat and tanh forms against the integral."""
    for name in ("sign", "sat", "tanh"):
        sw = SWITCH[name]
        numeric = df.first_harmonic(
            lambda s, ds, sw=sw: np.abs(s) ** alpha * sw(s, phi), A, nodes=512
        )
        assert df.power(A, alpha, name, phi) == pytest.approx(numeric.real, rel=2e-5), name
    assert df.power(1.0, 0.5, "sign", phi) == pytest.approx(1.1128, abs=1e-4)


@given(A=amplitudes, omega=st.floats(1e-2, 1e4), phi=layers)
@settings(max_examples=60, deadline=None)
def test_twisting_pair(A, omega, phi):
    """r1 sw(s) + r2 sw(s'): in phase with s and with s' = j omega s; with sign, the phase
    atan(r2 / r1) whatever A."""
    r1, r2 = 40.0, 20.0
    for name in ("sign", "sat", "tanh"):
        sw = SWITCH[name]
        numeric = df.first_harmonic(
            lambda s, ds, sw=sw: r1 * sw(s, phi) + r2 * sw(ds, phi), A, omega, nodes=512
        )
        expected = df.twisting(A, omega, r1, r2, name, phi)
        assert abs(expected - numeric) <= 2e-5 * abs(numeric), name
    relay = df.twisting(A, omega, r1, r2, "sign", phi)
    assert relay == pytest.approx(4.0 * (r1 + 1j * r2) / (math.pi * A), rel=1e-12)


@given(A=amplitudes, omega=st.floats(1e-2, 1e4), phi=layers, alpha=st.sampled_from([0.0, 0.5]))
@settings(max_examples=60, deadline=None)
def test_power_of_the_rate(A, omega, phi, alpha):
    """|s|^alpha sw(s'), the second-order law's twisting-type term, lies along j."""
    for name in ("sign", "sat", "tanh"):
        sw = SWITCH[name]
        numeric = df.first_harmonic(
            lambda s, ds, sw=sw: np.abs(s) ** alpha * sw(ds, phi), A, omega, nodes=512
        )
        expected = df.power_of_rate(A, omega, alpha, name, phi)
        assert abs(expected - numeric) <= 2e-5 * abs(numeric), name


def test_super_twisting_pair():
    """k1 |s|^(1/2) sw(s) + k2 int sw(s): the integral of the relay's first harmonic lags it
    by 90 degrees and is divided by omega."""
    A, omega = np.geomspace(1e-6, 1.0, 7), 265.0
    N = df.super_twisting(A, omega, 12.0, 20.0, "sign", 0.05)
    np.testing.assert_allclose(N.real, 12.0 * df.power(A, 0.5, "sign", 0.05), rtol=1e-14)
    np.testing.assert_allclose(N.imag, -20.0 * 4.0 / (np.pi * A * omega), rtol=1e-14)


def test_tables_join_their_asymptotes():
    """Outside the table the boundary-layer forms are their exact asymptotes: the linear
    regime (1/phi for tanh) below, the relay above; inside they meet them."""
    phi = 0.1
    small, large = (
        df.TABLE_LO * phi * np.array([0.5, 1.0, 2.0]),
        df.TABLE_HI * phi * np.array([0.5, 1.0, 2.0]),
    )
    np.testing.assert_allclose(df.tanh(small, phi), 1.0 / phi, rtol=1e-9)
    np.testing.assert_allclose(df.tanh(large, phi), df.sign(large), rtol=3e-6)
    np.testing.assert_allclose(
        df.power(large, 0.5, "sat", phi), df.power(large, 0.5, "sign", phi), rtol=1e-6
    )


def test_python_control_agrees_on_the_static_nonlinearities():
    control = pytest.importorskip("control")
    A = np.geomspace(0.01, 10.0, 5)
    saturation = control.saturation_nonlinearity(1.0)
    np.testing.assert_allclose(
        control.describing_function(saturation, A), df.sat(A, 1.0), rtol=1e-3
    )
    # python-control's quadrature samples the relay's jump: an error of order 1/num_points.
    relay = control.describing_function(lambda x: np.sign(x), A, num_points=2000)
    np.testing.assert_allclose(relay, df.sign(A), rtol=1e-3)
    rate = control.describing_function(lambda x: np.sqrt(abs(x)) * np.tanh(x / 0.2), A, 500)
    np.testing.assert_allclose(rate, df.power(A, 0.5, "tanh", 0.2), rtol=1e-3)


@given(name=st.text(max_size=8).filter(lambda n: n not in df.SWITCHING))
@settings(max_examples=30, deadline=None)
def test_an_unknown_switching_function_is_one_line(name):
    with pytest.raises(ConfigError) as info:
        df.switching(name, 1.0, 0.05)
    assert "\n" not in str(info.value) and "sign, sat, tanh" in str(info.value)
