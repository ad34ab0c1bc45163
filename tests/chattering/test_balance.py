"""The harmonic balance (docs/derivations.md, "Chattering prediction"): the closed forms of
the super-twisting and twisting cycles behind a lag and of a sampled relay, the direct
simulation of each lagged loop in s, no finite-frequency cycle for a static switching term
behind a single lag, and Loeb's criterion."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smcjax._chattering import describing as df
from smcjax._chattering.balance import balance_roots, harmonic_balance
from smcjax._chattering.loops import SwitchingLoop, switching_loop
from smcjax._chattering.measure import measure

# N of k1 |s|^(1/2) sign(s) is C k1 A^(-1/2): C = (4 / pi) int_0^(pi/2) sin^(3/2) = 1.1128.
C_HALF = 4.0 / math.pi * 0.5 * math.sqrt(math.pi) * math.gamma(1.25) / math.gamma(1.75)


def spec(name, switching="sign", boundary=0.05, alpha=0.5, **gains):
    return SimpleNamespace(
        name=name, gains=gains, switching=switching, boundary=boundary, alpha=alpha
    )


def super_twisting_cycle(k1, k2, lag):
    """N = a - j b with a = C k1 A^(-1/2), b = 4 k2 / (pi A omega); W = 1/(p (lag p + 1)):
    the phase gives b / a = 1 / (lag omega), so sqrt(A) = 4 k2 lag / (pi C k1), and the
    magnitude omega^2 = a / lag."""
    root = 4.0 * k2 * lag / (math.pi * C_HALF * k1)
    return math.sqrt(C_HALF * k1 / (root * lag)), root**2


def rk4(rhs, z, h, n):
    """n classic RK4 steps of z' = rhs(z) (plain floats: fast for a 3-state loop)."""
    out = np.empty((n, len(z)))
    for i in range(n):
        out[i] = z
        k1 = rhs(z)
        k2 = rhs([a + 0.5 * h * b for a, b in zip(z, k1, strict=True)])
        k3 = rhs([a + 0.5 * h * b for a, b in zip(z, k2, strict=True)])
        k4 = rhs([a + h * b for a, b in zip(z, k3, strict=True)])
        z = [
            a + h / 6 * (b + 2 * c + 2 * d + e)
            for a, b, c, d, e in zip(z, k1, k2, k3, k4, strict=True)
        ]
    return out


def sign(x):
    return float((x > 0) - (x < 0))


def test_the_issues_super_twisting_cycle():
    """lam 10, k1 12, k2 20, sign, lag 0.01 s: 265 rad/s (264.6), and the lagged loop in s
    simulated directly (s' = -a, lag a' = w - a, w = k1 |s|^(1/2) sign(s) + z, z' = k2
    sign(s)) cycles within 1 % of it, with the predicted amplitudes of s and w."""
    loop = switching_loop(spec("super_twisting", lam=10.0, k1=12.0, k2=20.0))
    balance = harmonic_balance(loop, 0.01, 0.0)
    omega, A = super_twisting_cycle(12.0, 20.0, 0.01)
    assert balance.frequency == pytest.approx(omega, rel=1e-9)
    assert balance.amplitude == pytest.approx(A, rel=1e-9)
    assert round(balance.frequency) == 265

    def field(z):
        s, a, v = z
        w = 12.0 * math.sqrt(abs(s)) * sign(s) + v
        return [-a, (w - a) / 0.01, 20.0 * sign(s)]

    h, n = 2e-5, 25_000
    out = rk4(field, [0.01, 0.0, 0.0], h, n)
    t = np.arange(n) * h
    steady = t >= 0.25
    w = 12.0 * np.sqrt(np.abs(out[:, 0])) * np.sign(out[:, 0]) + out[:, 2]
    cycle = measure(t[steady], out[steady, 0], w[steady])
    assert cycle.frequency == pytest.approx(balance.frequency, rel=0.01)
    assert cycle.amplitude_s == pytest.approx(balance.amplitude, rel=0.03)
    assert cycle.amplitude_u == pytest.approx(abs(balance.gain) * balance.amplitude, rel=0.03)


@given(k1=st.floats(1.0, 100.0), k2=st.floats(1.0, 100.0), lag=st.floats(1e-4, 0.1))
@settings(max_examples=15, deadline=None)
def test_super_twisting_closed_form(k1, k2, lag):
    balance = harmonic_balance(switching_loop(spec("super_twisting", k1=k1, k2=k2)), lag, 0.0)
    omega, A = super_twisting_cycle(k1, k2, lag)
    assert balance.frequency == pytest.approx(omega, rel=1e-9)
    assert balance.amplitude == pytest.approx(A, rel=1e-9)


def test_super_twisting_inside_its_boundary_layer():
    """With sat and a layer wider than the cycle the integral term is linear, k2 s / phi,
    and the balance's imaginary part gives omega^2 = k2 / phi exactly; its real part
    k1 N(A) = lag omega^2 gives A."""
    k1, k2, lag, phi = 12.0, 20.0, 0.01, 0.001
    loop = switching_loop(spec("super_twisting", "sat", phi, k1=k1, k2=k2))
    balance = harmonic_balance(loop, lag, 0.0)
    assert balance.frequency == pytest.approx(math.sqrt(k2 / phi), rel=1e-9)
    inside = 4.0 / math.pi * 0.5 * math.sqrt(math.pi) * math.gamma(1.75) / math.gamma(2.25)
    assert balance.amplitude == pytest.approx((lag * k2 / (k1 * inside)) ** 2, rel=1e-5)
    assert balance.amplitude < phi


def twisting_cycle(r1, r2, lag):
    """N = (4 / (pi A)) (r1 + j r2), W = 1/(p^2 (lag p + 1)): omega = r2 / (r1 lag) and
    A = 4 sqrt(r1^2 + r2^2) / (pi omega^2 sqrt(1 + lag^2 omega^2))."""
    omega = r2 / (r1 * lag)
    return omega, 4 * math.hypot(r1, r2) / (math.pi * omega**2 * math.hypot(1, lag * omega))


def test_the_twisting_entry_balances_as_its_closed_form_and_its_loop():
    """The ``twisting`` entry (ready for the law: r1 = 40, r2 = 20, lag 0.01 s): 50 rad/s,
    and the lagged loop s'' = -a, lag a' = r1 sign(s) + r2 sign(s') - a simulated directly
    within 4 %."""
    r1, r2, lag = 40.0, 20.0, 0.01
    balance = harmonic_balance(switching_loop(spec("twisting", r1=r1, r2=r2)), lag, 0.0)
    omega, A = twisting_cycle(r1, r2, lag)
    assert balance.frequency == pytest.approx(omega, rel=1e-9)
    assert balance.amplitude == pytest.approx(A, rel=1e-9)

    def field(z):
        s, ds, a = z
        return [ds, -a, (r1 * sign(s) + r2 * sign(ds) - a) / lag]

    h, n = 5e-5, 20_000
    out = rk4(field, [0.01, 0.0, 0.0], h, n)
    t = np.arange(n) * h
    steady = t >= 0.5
    cycle = measure(t[steady], out[steady, 0], out[steady, 2])
    assert cycle.frequency == pytest.approx(omega, rel=0.04)
    assert cycle.amplitude_s == pytest.approx(A, rel=0.04)


@given(r1=st.floats(1.0, 100.0), ratio=st.floats(0.05, 0.95), lag=st.floats(1e-4, 0.1))
@settings(max_examples=15, deadline=None)
def test_twisting_closed_form(r1, ratio, lag):
    r2 = ratio * r1
    balance = harmonic_balance(switching_loop(spec("twisting", r1=r1, r2=r2)), lag, 0.0)
    omega, A = twisting_cycle(r1, r2, lag)
    assert balance.frequency == pytest.approx(omega, rel=1e-9)
    assert balance.amplitude == pytest.approx(A, rel=1e-9)


@given(eps=st.floats(0.1, 100.0), T=st.floats(1e-4, 0.1))
@settings(max_examples=15, deadline=None)
def test_a_sampled_relay_cycles_at_twice_the_sample_time(eps, T):
    """s' = -eps sign(s(t_k)) held: the hold's half-sample delay puts the balance at
    omega = pi / T, A = 4 eps T / pi^2, exactly the first harmonic of the cycle the sampled
    relay runs (a triangle of period 2 T between -eps T / 2 and eps T / 2)."""
    loop = switching_loop(spec("smc", lam=1.0, k=0.0, eps=eps))
    balance = harmonic_balance(loop, None, 0.5 * T)
    assert balance.frequency == pytest.approx(math.pi / T, rel=1e-9)
    assert balance.amplitude == pytest.approx(4 * eps * T / math.pi**2, rel=1e-9)
    t = np.linspace(0.0, 40 * T, 4001)[:-1]
    phase = (t / T) % 2.0
    triangle = eps * T * np.where(phase < 1.0, 0.5 - phase, phase - 1.5)
    cycle = measure(t, triangle, -eps * np.sign(triangle))
    assert cycle.frequency == pytest.approx(math.pi / T, rel=1e-3)
    assert cycle.amplitude_s == pytest.approx(balance.amplitude, rel=1e-3)


STATIC_LAWS = [
    spec("smc", lam=10.0, k=35.0, eps=1.5),
    spec("smc", "sat", lam=10.0, k=0.0, eps=20.0),
    spec("pid_smc", "tanh", Kp=105.0, Ki=4.0, Kd=0.8, k=35.0, ksc=1.5),
    spec("pid_smc_eq", Kp=105.0, Ki=4.0, Kd=0.8, eps=1.0),
    spec("pi_smc", "sat", Kp=105.0, Ki=4.2, k=35.0, ksc=1.5),
]


@given(law=st.sampled_from(STATIC_LAWS), lag=st.floats(1e-4, 1.0))
@settings(max_examples=20, deadline=None)
def test_a_static_switching_term_behind_a_single_lag_has_no_cycle(law, lag):
    """-1/N(A) lies on the negative real axis, which the lagged loop's phase
    -90 - atan(omega lag) degrees reaches only as omega -> infinity."""
    assert harmonic_balance(switching_loop(law), lag, 0.0).frequency is None


def test_loeb_tells_an_unstable_cycle():
    """A dead zone's N rises with A (0 inside the zone, k far outside): behind a lag and a
    delay the balance has a root, but an amplitude above it grows (the loop's gain rises)
    and one below it decays; Loeb's criterion marks it unstable and no cycle is predicted.
    The relay behind the same loop is stable."""
    k, width, lag, delay = 2000.0, 0.01, 0.01, 0.002

    def dead_zone(A, omega):
        return k * (1.0 - width * df.sat(A, width)) + 0j * np.asarray(omega)

    loop = SwitchingLoop(dead_zone, order=1, input_scale=1.0, describes="dead zone")
    roots = balance_roots(loop, lag, delay)
    assert roots and not any(stable for *_, stable in roots)
    assert harmonic_balance(loop, lag, delay).frequency is None
    relay = switching_loop(spec("smc", lam=1.0, k=0.0, eps=1.0))
    assert all(stable for *_, stable in balance_roots(relay, lag, delay))
    assert harmonic_balance(relay, lag, delay).frequency is not None


def test_the_balance_needs_a_lag_or_a_delay():
    with pytest.raises(ValueError):
        harmonic_balance(switching_loop(spec("smc", lam=1.0, k=0.0, eps=1.0)), None, 0.0)
