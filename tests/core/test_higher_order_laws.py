"""The higher-order sliding modes on the output error (docs/derivations.md, "Higher-order
sliding modes"): twisting, Levant's quasi-continuous 2-SMC and the arbitrary-order
quasi-continuous law ``hosm``.

Each imposes its prescribed e^(r) on the exact model (checked against Levant's controllers
written out, independently of the recursion that computes them), brings e, ..., e^(r-1) to
zero in finite time (the convergence time scales with the initial error as homogeneity says,
and the time to reach each tenfold smaller band shrinks geometrically, where an exponential
convergence would take the same time for each), and holds |e| = O(T^r) when the control is
sampled with period T.
"""

import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._sim.simulate import SimulationConfig, rollout

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


class Chain(NamedTuple):
    """y^(r) = b u + d: the chain of r integrators."""

    b: float = 1.0


def chain_terms(x, p):
    return 0.0 * x[0], p.b + 0.0 * x[0]


# The chains of 1 to 4 integrators as a user's plants in normal form (ControlAffine), made
# once: the same plant object reuses the compiled rollouts between tests.
CHAINS = {
    r: sj.plants.ControlAffine(
        chain_terms,
        name=f"chain_of_{r}",
        states=tuple(f"y{i}" for i in range(r)),
        params=Chain(),
        x0=(0.0,) * r,
    )
    for r in (1, 2, 3, 4)
}


def chain(r: int):
    return CHAINS[r]


def steady_error(sol, after: float) -> float:
    ts, e = np.asarray(sol.ts), np.abs(np.asarray(sol.e))
    return float(np.max(e[ts >= after - 1e-9]))


def slope(dts, errors) -> float:
    """The log-log slope of the errors against the steps (least squares)."""
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


# --- the prescribed e^(r), against Levant's controllers written out -------------------------
def levant(sigma, k):
    """Levant's quasi-continuous controllers of orders 1 to 4 as the 2005 paper prints them
    (IEEE TAC 50(11), eq. (8)): sigma^(r)* for r = len(sigma)."""
    r = len(sigma)
    s = sigma

    def sgn_pow(x, p):
        return np.abs(x) ** p * np.sign(x)

    if r == 1:
        return -k * np.sign(s[0])
    if r == 2:
        return -k * (s[1] + sgn_pow(s[0], 0.5)) / (np.abs(s[1]) + np.abs(s[0]) ** 0.5)
    if r == 3:
        n1 = np.abs(s[1]) + np.abs(s[0]) ** (2 / 3)
        num = s[2] + 2.0 * n1 ** (-0.5) * (s[1] + sgn_pow(s[0], 2 / 3))
        return -k * num / (np.abs(s[2]) + 2.0 * n1**0.5)
    n1 = np.abs(s[1]) + 0.5 * np.abs(s[0]) ** 0.75
    phi2 = s[2] + n1 ** (-1 / 3) * (s[1] + 0.5 * sgn_pow(s[0], 0.75))
    n2 = np.abs(s[2]) + n1 ** (2 / 3)
    num = s[3] + 3.0 * phi2 * n2 ** (-0.5)
    return -k * num / (np.abs(s[3]) + 3.0 * n2**0.5)


def closed_loop_derivative(system, gains, params, states, t):
    """e^(r) = y_d^(r) - y^(r) of the closed loop at each state (no disturbance, exact
    model), y^(r) = F + G u with the law's u."""
    plant, r = system.plant, system.plant.relative_degree

    def one(x):
        control = system.control(t, x, gains, params)
        F, G = plant.affine_terms(x, params)
        errors = sj.control.error_signals(t, x, plant, params, system.reference).errors
        return jnp.stack(errors), system.reference.derivatives(t, r)[r] - (F + G * control.u)

    return jax.jit(jax.vmap(one))(jnp.asarray(states))


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_hosm_imposes_levants_controller_of_every_order(r):
    """On the exact model e^(r) = -k Psi(e, e'/lam, ..., e^(r-1)/lam^(r-1)), the recursion
    equal to the paper's written-out controllers to rounding, at states of every sign and
    scale (lam = 1.7 exercises the time scale)."""
    k, lam = 7.5, 1.7
    system = sj.ClosedLoop(
        plant=chain(r),
        controller=sj.control.HOSM(),
        reference=sj.signals.SineReference(amplitude=0.4, omega=1.3),
        disturbance=sj.signals.NoDisturbance(),
    )
    rng = np.random.default_rng(r)
    states = rng.normal(size=(64, r)) * 10.0 ** rng.uniform(-4, 1, size=(64, r))
    gains = {"k": jnp.asarray(k), "lam": jnp.asarray(lam)}
    errors, derivative = closed_loop_derivative(system, gains, Chain(), states, 0.7)
    errors = np.asarray(errors)
    scaled = [errors[:, i] / lam**i for i in range(r)]
    np.testing.assert_allclose(np.asarray(derivative), levant(scaled, k), rtol=1e-12, atol=1e-12)


def test_twisting_and_quasi_continuous_impose_their_laws_on_van_der_pol():
    """e'' = -r1 sign(e) - r2 sign(e') and e'' = -k (e' + |e|^(1/2) sign e)/(|e'| + |e|^(1/2))
    on the exact Van der Pol model (its F and the reference's y_d'' cancelled)."""
    rng = np.random.default_rng(0)
    states = rng.normal(size=(64, 2)) * 10.0 ** rng.uniform(-4, 0, size=(64, 2))
    reference = sj.signals.SineReference(amplitude=0.1, omega=1.0)
    plant = sj.plants.VanDerPol()
    for law, gains in (
        (sj.control.Twisting(), {"r1": 40.0, "r2": 20.0}),
        (sj.control.QuasiContinuous(), {"k": 50.0}),
    ):
        system = sj.ClosedLoop(plant, law, reference, sj.signals.NoDisturbance())
        gains = {name: jnp.asarray(value) for name, value in gains.items()}
        errors, derivative = closed_loop_derivative(
            system, gains, plant.default_params(), states, 0.3
        )
        e, de = np.asarray(errors).T
        if "r1" in gains:
            expected = -40.0 * np.sign(e) - 20.0 * np.sign(de)
        else:
            expected = levant([e, de], 50.0)
        np.testing.assert_allclose(np.asarray(derivative), expected, rtol=1e-12, atol=1e-12)


# --- finite time: homogeneity ---------------------------------------------------------------
def band_entry_times(system, gains, r, kappas, tolerances, t1):
    """For each dilation kappa, the time after which |e| stays below kappa^r tol, from
    e(0) = kappa^r (the other derivatives 0), no disturbance, constant reference 0."""
    config = SimulationConfig(t1=t1, dt=1e-3)
    x0s = jnp.asarray([[kappa**r] + [0.0] * (r - 1) for kappa in kappas])
    sols = jax.jit(jax.vmap(lambda x0: rollout(system, gains, Chain(), x0, config)))(x0s)
    ts, es = np.asarray(sols.ts[0]), np.abs(np.asarray(sols.e))
    times = np.empty((len(kappas), len(tolerances)))
    for i, kappa in enumerate(kappas):
        for j, tol in enumerate(tolerances):
            above = np.nonzero(es[i] > tol * kappa**r)[0]
            assert above[-1] + 1 < len(ts), "never entered the band"
            times[i, j] = ts[above[-1] + 1]
    return times


@pytest.mark.parametrize(
    ("law", "r", "gains", "t1"),
    [
        (sj.control.Twisting(), 2, {"r1": 2.0, "r2": 1.0}, 19.0),
        (sj.control.QuasiContinuous(), 2, {"k": 5.0}, 8.0),
        (sj.control.HOSM(), 3, {"k": 50.0, "lam": 1.0}, 14.0),
    ],
    ids=["twisting", "quasi-continuous", "hosm-3"],
)
def test_convergence_is_finite_time_with_the_homogeneous_scaling(law, r, gains, t1):
    """The closed loop e^(r) = -law(e, ..., e^(r-1)) is homogeneous: from kappa^r e0 it runs
    the same trajectory kappa times slower, so every band-entry time scales by kappa. Finite
    time: from each band to the next, a hundredfold narrower, the time shrinks by about
    100^(-1/r) (0.1 for r = 2, 0.22 for r = 3; measured 0.10, 0.10 and 0.34), so the times
    sum to a finite limit; an exponential convergence would take the same time for each."""
    system = sj.ClosedLoop(
        plant=chain(r),
        controller=law,
        reference=sj.signals.ConstantReference(0.0),
        disturbance=sj.signals.NoDisturbance(),
    )
    gains = {name: jnp.asarray(value) for name, value in gains.items()}
    kappas = np.array([1.0, 2.0, 4.0])
    tolerances = (1e-2, 1e-4, 1e-6)
    times = band_entry_times(system, gains, r, kappas, tolerances, t1)
    # To 1 %: the step is not dilated with the trajectory.
    expected = np.broadcast_to(times[0], times.shape)
    np.testing.assert_allclose(times / kappas[:, None], expected, rtol=1e-2)
    first, second = np.diff(times[0])
    assert 0 < second < 0.5 * first
    if isinstance(law, sj.control.Twisting):
        # From (e0, 0) each half-turn takes sqrt(2 e0 / (r1 - r2)) (1 + q) and leaves the
        # amplitude q e0, q = (r1 - r2)/(r1 + r2): the total is a geometric series
        # (docs/derivations.md), 4.461 s here; the last band is entered just before.
        r1, r2 = float(gains["r1"]), float(gains["r2"])
        q = (r1 - r2) / (r1 + r2)
        total = math.sqrt(2.0 / (r1 - r2)) * (1.0 + q) / (1.0 - math.sqrt(q))
        assert total - 0.02 < times[0, -1] <= total


# --- accuracy in the sample step ------------------------------------------------------------
@pytest.mark.parametrize("example", ["twisting_van_der_pol", "quasi_continuous_van_der_pol"])
def test_second_order_laws_hold_van_der_pol_against_d_10_sin_t(example):
    """Against d = 10 sin t the steady |e| (after 3 s) is below 1e-3 at dt = 1e-3 s and
    shrinks about fourfold per halving of dt: the 2-sliding accuracy of a fixed-step RK4
    loop, log-log slope in [1.6, 2.4] over dt = 4, 2 and 1 ms."""
    scenario = sj.load_scenario(EXAMPLES / f"{example}.toml")
    dts = (4e-3, 2e-3, 1e-3)
    errors = []
    for dt in dts:
        system, params, x0, config = sj.build_closed_loop(scenario.replace(t1=5.0, dt=dt))
        sol = sj.simulate(system, scenario.controller.gains, params, x0, config)
        assert not bool(sol.diverged)
        errors.append(steady_error(sol, 3.0))
    assert errors[-1] < 1e-3
    assert 1.6 <= slope(dts, errors) <= 2.4


def test_twisting_sampled_holds_e_to_the_square_of_the_sample_time():
    """With u held over each sample the twisting algorithm's accuracy is |e| = O(T^2)."""
    scenario = sj.load_scenario(EXAMPLES / "twisting_van_der_pol.toml")
    dts = (4e-3, 2e-3, 1e-3)
    errors = []
    for dt in dts:
        sampled = scenario.replace(t1=5.0, dt=dt, mode="sampled", sample_time=dt)
        system, params, x0, config = sj.build_closed_loop(sampled)
        errors.append(
            steady_error(sj.simulate(system, sampled.controller.gains, params, x0, config), 3.0)
        )
    assert errors[-1] < 1e-3
    assert 1.6 <= slope(dts, errors) <= 2.4


def test_hosm_holds_the_lagged_motor_to_the_cube_of_the_sample_time():
    """examples/hosm_dc_motor_lag.toml (relative degree 3), sampled: e, e', e'' reach zero
    within about 1 s, then |e| = O(T^3) in the sample time T (slope in [2.5, 3.5] over 0.5,
    0.25 and 0.125 ms; from 1 ms, where the order is still 2.1, the slope is 2.6)."""
    scenario = sj.load_scenario(EXAMPLES / "hosm_dc_motor_lag.toml")
    dts = (5e-4, 2.5e-4, 1.25e-4)
    errors = []
    for dt in dts:
        sampled = scenario.replace(t1=2.5, dt=dt, mode="sampled", sample_time=dt)
        system, params, x0, config = sj.build_closed_loop(sampled)
        sol = sj.simulate(system, sampled.controller.gains, params, x0, config)
        assert not bool(sol.diverged)
        errors.append(steady_error(sol, 1.5))
    assert errors[0] < 1e-5
    assert 2.5 <= slope(dts, errors) <= 3.5


@pytest.mark.parametrize(
    ("r", "gains", "dts"),
    [
        (1, {"k": 20.0, "lam": 1.0}, (4e-3, 2e-3, 1e-3)),
        (4, {"k": 3200.0, "lam": 4.0}, (4e-3, 2e-3, 1e-3)),
    ],
    ids=["r=1", "r=4"],
)
def test_hosm_accuracy_is_of_the_order_of_the_relative_degree(r, gains, dts):
    """On the chain of r integrators against d = 5 sin 3t, tracking 0.5 sin 2t from a 0.05
    offset, sampled with period T: |e| = O(T^r) (r = 1: the relay; r = 4 with lam = 4 and
    k = 4^4 x 12.5, Levant's law run four times faster)."""
    system = sj.ClosedLoop(
        plant=chain(r),
        controller=sj.control.HOSM(),
        reference=sj.signals.SineReference(amplitude=0.5, omega=2.0),
        disturbance=sj.signals.SineDisturbance(amplitude=5.0, omega=3.0),
    )
    x0 = jnp.asarray([0.05, 1.0, 0.0, -4.0][:r])
    gains = {name: jnp.asarray(value) for name, value in gains.items()}
    errors = []
    for dt in dts:
        config = SimulationConfig(t1=3.0, dt=dt, mode="sampled", sample_time=dt)
        sol = sj.simulate(system, gains, Chain(), x0, config)
        assert not bool(sol.diverged)
        errors.append(steady_error(sol, 2.0))
    assert r - 0.5 <= slope(dts, errors) <= r + 0.5


def test_relay_error_is_bounded_by_the_step():
    """hosm of order 1 is the relay e' = -k sign(e) - d: sampled, |e| <= (k + |d|) T."""
    system = sj.ClosedLoop(
        plant=chain(1),
        controller=sj.control.HOSM(),
        reference=sj.signals.SineReference(amplitude=0.5, omega=2.0),
        disturbance=sj.signals.SineDisturbance(amplitude=5.0, omega=3.0),
    )
    dt = 1e-3
    config = SimulationConfig(t1=3.0, dt=dt, mode="sampled", sample_time=dt)
    gains = {"k": jnp.asarray(20.0), "lam": jnp.asarray(1.0)}
    sol = sj.simulate(system, gains, Chain(), jnp.asarray([0.05]), config)
    assert steady_error(sol, 1.0) <= (20.0 + 5.0) * dt * (1 + 1e-9)
    assert math.isfinite(float(sol.metrics["ise"]))
