"""The online metrics on synthetic signals with known answers.

The records are folded exactly as a rollout folds them (``update_metrics`` once per grid
point with trapezoidal weights dt/2, dt, ..., dt, dt/2, then ``finalize_metrics``), so these
checks pin the definitions independently of any plant or solver.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from smcjax import _jax_setup  # noqa: F401  (float64, as every public smcjax entry point)
from smcjax._sim.metrics import (
    MetricContext,
    StepRecord,
    finalize_metrics,
    init_metrics,
    update_metrics,
)


@jax.jit
def _fold(record, ctx, diverged):
    n = record.t.shape[0]
    weights = jnp.full(n, ctx.dt).at[0].set(0.5 * ctx.dt).at[-1].set(0.5 * ctx.dt)

    def body(state, inputs):
        r, w = inputs
        return update_metrics(state, r, w, ctx), None

    state, _ = jax.lax.scan(body, init_metrics(), (record, weights))
    return finalize_metrics(state, ctx, diverged)


def fold(t1, dt, *, y=None, e=None, u=None, s=None, ds=None, abs_g=None, diverged=False, **ctx):
    """Metrics of signals sampled on t_n = n dt, n = 0..t1/dt (callables of t or arrays);
    ``ctx`` overrides the MetricContext defaults (y0 = 0, y_final = 1, scale |y_final - y0|,
    band 0.02, hf_tau 0.1, boundary 0.05, g_threshold 0.05)."""
    ts = np.arange(int(round(t1 / dt)) + 1) * dt
    ctx = {
        "y0": 0.0,
        "y_final": 1.0,
        "band": 0.02,
        "hf_tau": 0.1,
        "boundary": 0.05,
        "g_threshold": 0.05,
        **ctx,
        "t1": t1,
        "dt": dt,
    }
    ctx.setdefault("scale", abs(ctx["y_final"] - ctx["y0"]))
    y_final = ctx["y_final"]

    def sample(signal, default):
        if signal is None:
            signal = default
        return np.asarray(signal(ts) if callable(signal) else signal, dtype=float) + 0 * ts

    y = sample(y, 0.0)
    record = StepRecord(
        t=jnp.asarray(ts),
        y=jnp.asarray(y),
        e=jnp.asarray(sample(e, y_final - y)),
        u=jnp.asarray(sample(u, 0.0)),
        s=jnp.asarray(sample(s, 0.0)),
        ds=jnp.asarray(sample(ds, 0.0)),
        abs_g=jnp.asarray(sample(abs_g, 1.0)),
    )
    context = MetricContext(**{k: jnp.asarray(v, dtype=float) for k, v in ctx.items()})
    metrics = _fold(record, context, jnp.asarray(diverged))
    return {k: float(v) for k, v in metrics.items()}


TAU, T1, DT = 0.5, 5.0, 1e-3


def test_first_order_step_rise_and_settling():
    """y = 1 - exp(-t/tau): 10-90 % rise time tau ln 9 and 2 % settling time tau ln 50, both
    to within one step; no overshoot."""
    m = fold(T1, DT, y=lambda t: 1 - np.exp(-t / TAU))
    assert abs(m["rise_time"] - TAU * math.log(9)) <= DT + 1e-12
    assert abs(m["settling_time"] - TAU * math.log(50)) <= DT + 1e-12
    assert m["overshoot"] == pytest.approx(0.0, abs=1e-15)


def test_falling_step_uses_direction_of_travel():
    """The same response going down (1 -> 0): the same rise and settling times."""
    m = fold(T1, DT, y=lambda t: np.exp(-t / TAU), y0=1.0, y_final=0.0)
    assert abs(m["rise_time"] - TAU * math.log(9)) <= DT + 1e-12
    assert abs(m["settling_time"] - TAU * math.log(50)) <= DT + 1e-12
    assert m["overshoot"] == pytest.approx(0.0, abs=1e-15)


def test_integral_errors_of_exponential():
    """e = exp(-t/tau) on [0, T]: ISE = tau/2 (1 - e^{-2T/tau}), IAE = tau (1 - e^{-T/tau}),
    ITAE = tau^2 (1 - (1 + T/tau) e^{-T/tau}); the trapezoid rule's error is O(dt^2)
    (dt^2/12 times the jump of the integrand's derivative)."""
    m = fold(T1, DT, y=lambda t: 1 - np.exp(-t / TAU))
    decay = math.exp(-T1 / TAU)
    bound = DT**2 / TAU
    assert m["ise"] == pytest.approx(TAU / 2 * (1 - decay**2), abs=bound)
    assert m["iae"] == pytest.approx(TAU * (1 - decay), abs=bound)
    assert m["itae"] == pytest.approx(TAU**2 * (1 - (1 + T1 / TAU) * decay), abs=bound)
    assert abs(m["ise"] - TAU / 2) > 0 and abs(m["ise"] - TAU / 2) < 1e-6


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6])
def test_underdamped_overshoot(zeta):
    """A unit step through wn^2 / (s^2 + 2 zeta wn s + wn^2) overshoots by
    exp(-zeta pi / sqrt(1 - zeta^2)), measured in the direction of travel both ways."""
    wn = 5.0
    wd = wn * math.sqrt(1 - zeta**2)

    def step(t):
        return 1 - np.exp(-zeta * wn * t) * (
            np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
        )

    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    up = fold(T1, DT, y=step)
    assert up["overshoot"] == pytest.approx(expected, abs=1e-5)
    down = fold(T1, DT, y=lambda t: 2 - step(t), y0=2.0, y_final=1.0)
    assert down["overshoot"] == pytest.approx(expected, abs=1e-5)


@pytest.mark.parametrize("periods", [1, 2, 5])
def test_total_variation_of_sine(periods):
    """chattering = sum |u_n - u_{n-1}|: a sine of amplitude A over k whole periods, sampled
    at its peaks, has total variation 4 A k; effort = int u^2 = A^2 k P / 2."""
    amplitude, period = 2.5, 0.4
    t1 = periods * period
    m = fold(t1, t1 / 1000, u=lambda t: amplitude * np.sin(2 * np.pi * t / period))
    assert m["chattering"] == pytest.approx(4 * amplitude * periods, rel=1e-12)
    assert m["max_abs_u"] == pytest.approx(amplitude, rel=1e-12)
    assert m["effort"] == pytest.approx(amplitude**2 * periods * period / 2, rel=1e-9)


def test_chattering_power_separates_fast_from_slow():
    """chattering_hf_power is the mean square of u minus its low-pass (time constant tau):
    0 for a constant u, ~(A^2/2) (w tau)^2 / (1 + (w tau)^2) for a fast sine, and small for a
    sine much slower than 1/tau."""
    t1, dt, tau = 10.0, 1e-3, 0.1
    assert fold(t1, dt, u=3.0, hf_tau=tau)["chattering_hf_power"] == pytest.approx(0, abs=1e-20)
    w = 2 * math.pi / 0.1
    fast = fold(t1, dt, u=lambda t: np.sin(w * t), hf_tau=tau)["chattering_hf_power"]
    assert fast == pytest.approx(0.5 * (w * tau) ** 2 / (1 + (w * tau) ** 2), rel=0.03)
    slow = fold(t1, dt, u=lambda t: np.sin(0.1 * t), hf_tau=tau)["chattering_hf_power"]
    assert slow < 1e-3 * fast


def test_reaching_time():
    """The first grid time with |s| <= phi: ln(s0/phi) for s = s0 exp(-t); 0 if s starts
    inside the layer; NaN if it never gets there."""
    dt = 1e-3
    m = fold(5.0, dt, s=lambda t: -np.exp(-t), boundary=0.05)
    assert 0 <= m["reaching_time"] - math.log(20) <= dt
    assert fold(1.0, dt, s=0.01, boundary=0.05)["reaching_time"] == 0.0
    assert math.isnan(fold(1.0, dt, s=lambda t: 1 + t, boundary=0.05)["reaching_time"])


def test_lyapunov_fraction_counts_outside_points():
    """Among grid points with |s| > phi, the fraction with s s' <= 0 (V' <= 0): here 4 of 7
    (points inside the layer are ignored, s s' = 0 counts as decreasing); 1 when s never
    leaves the layer."""
    s = [2.0, 2.0, -2.0, -2.0, 1.0, 1.0, 1.0, 0.01, -0.02]
    ds = [-1.0, 1.0, 1.0, 5.0, 0.0, 3.0, 2.0, 9.0, -9.0]
    m = fold(0.8, 0.1, s=s, ds=ds, boundary=0.05)
    assert m["lyapunov_fraction"] == pytest.approx(4 / 7, rel=1e-6)  # precision: next test
    m = fold(0.8, 0.1, s=[0.01] * 9, ds=[1.0] * 9, boundary=0.05)
    assert m["lyapunov_fraction"] == 1.0


def test_lyapunov_fraction_has_float64_resolution():
    """The fraction is an exact count ratio, so it is exact in float64 for any count: for
    s = cos t, s' = sin t (V' > 0 half the time) it equals the NumPy count to 1e-12."""
    dt, t1, phi = 1e-3, 5.0, 0.05
    ts = np.arange(int(round(t1 / dt)) + 1) * dt
    s, ds = np.cos(ts), np.sin(ts)
    outside = np.abs(s) > phi
    expected = np.count_nonzero(outside & (s * ds <= 0)) / np.count_nonzero(outside)
    m = fold(t1, dt, s=s, ds=ds, boundary=phi)
    assert m["lyapunov_fraction"] == pytest.approx(expected, rel=1e-12)


def test_near_singular_steps_and_min_gain():
    """near_singular_steps counts grid points with |G| strictly below g_min; min_abs_g is
    the smallest |G| seen."""
    abs_g = [1.0, 0.04, 0.01, 0.05, 0.2, 0.049, 0.3, 0.051, 2.0]
    m = fold(0.8, 0.1, abs_g=abs_g, g_threshold=0.05)
    assert m["near_singular_steps"] == 3
    assert m["min_abs_g"] == 0.01


@pytest.mark.parametrize("level", [0.3, -0.3])
def test_steady_state_error_of_constant_error(level):
    """The steady-state error is the mean |e| over the last 10 % of the horizon: for a
    constant error it is that constant's magnitude, whatever dt."""
    m = fold(1.0, 0.01, e=level)
    assert m["steady_state_error"] == pytest.approx(abs(level), rel=1e-9)


def test_steady_state_error_of_ramp():
    """For |e| = t on [0, 1] the mean over [0.9, 1] is 0.95 (the trapezoid rule is exact for
    a linear integrand)."""
    m = fold(1.0, 0.01, e=lambda t: t)
    assert m["steady_state_error"] == pytest.approx(0.95, rel=1e-9)


def test_settling_time_edge_cases():
    """0 if |e| never leaves the band, NaN if it is outside at t1 or the rollout diverged."""
    assert fold(1.0, 0.01, e=0.001)["settling_time"] == 0.0
    assert math.isnan(fold(1.0, 0.01, e=lambda t: t)["settling_time"])
    assert math.isnan(fold(1.0, 0.01, e=0.001, diverged=True)["settling_time"])
