"""The measured cycle (docs/derivations.md, "Chattering prediction"): the dominant frequency
and first-harmonic amplitudes of a cycle riding on slow motion, and the windows that show
none."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smcjax._chattering.measure import measure, peak_frequency


@given(
    omega=st.floats(100.0, 2000.0),
    amplitude=st.floats(1e-8, 1e3),
    phase=st.floats(0.0, 2 * math.pi),
    trend=st.floats(-10.0, 10.0),
    slow=st.floats(0.0, 100.0),
)
@settings(max_examples=60, deadline=None)
def test_a_cycle_on_slow_motion(omega, amplitude, phase, trend, slow):
    """A sinusoid of 16 or more cycles in the window plus a line and a slow sine of up to 100
    times its amplitude (the disturbance's own motion, at 1 rad/s): its frequency within
    0.2 %, its amplitude within 1 %, and u's at the same frequency, u riding on a slow sine
    of 10 times its amplitude; the third harmonic (a square-ish wave's) is outside the first
    harmonic's band."""
    t = np.arange(20_000) * 5e-5
    cycle = amplitude * np.sin(omega * t + phase)
    s = cycle + amplitude * (trend * t + slow * np.sin(t))
    u = -3.0 * cycle + amplitude * (0.3 * np.sin(3 * omega * t) + 30.0 * np.cos(t))
    result = measure(t, s, u)
    assert result.reason is None
    assert result.frequency == pytest.approx(omega, rel=2e-3)
    assert result.amplitude_s == pytest.approx(amplitude, rel=1e-2)
    assert result.amplitude_u == pytest.approx(3.0 * amplitude, rel=1e-2)


@pytest.mark.parametrize(
    "s, reason",
    [
        (np.full(1000, 0.25), "does not oscillate"),
        (np.linspace(0.0, 1.0, 1000), "does not oscillate"),
        (np.r_[np.zeros(999), np.nan], "diverged"),
        (np.sin(np.arange(20)), "holds 20 samples"),
    ],
)
def test_windows_without_a_cycle_say_why(s, reason):
    t = np.arange(s.size) * 1e-3
    result = measure(t, s, np.zeros_like(s))
    assert result.frequency is None and result.amplitude_s is None
    assert reason in result.reason


@given(
    samples=st.integers(8, 400),
    seed=st.integers(0, 2**32 - 1),
    slope=st.floats(-1e3, 1e3),
    decay=st.floats(0.0, 50.0),
)
@settings(max_examples=80, deadline=None)
def test_a_peak_frequency_is_positive_or_none(samples, seed, slope, decay):
    """Whatever the window holds (noise, a ramp, a decaying slow motion), the measured
    frequency is a positive number or None, never negative."""
    t = np.linspace(0.0, 1.0, samples)
    x = slope * t + np.exp(-decay * t) + np.random.default_rng(seed).normal(size=samples)
    omega = peak_frequency(t, x)
    assert omega is None or (math.isfinite(omega) and omega > 0)
