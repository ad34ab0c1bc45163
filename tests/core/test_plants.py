"""Physics of the plant models: conservation laws, equilibria, singularities, the tank's empty
state, the DC-motor actuator, the Van der Pol equation and parameter scaling."""

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax.control import AbstractController, error_signals
from smcjax.plants import (
    CartPole,
    CartPoleParams,
    ConicalTank,
    InvertedPendulum,
    PendulumParams,
    VanDerPol,
    VanDerPolParams,
)
from smcjax.signals import ConstantReference, NoDisturbance

PROPERTY = settings(max_examples=40, deadline=None, database=None, derandomize=True)
finite = st.floats(-1e3, 1e3, allow_nan=False)
angles = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)


# --- cart-pole conservation laws ----------------------------------------------------------


def _free_cart_pole(dt):
    """u = 0, b = 0, d = 0 from a large swing (theta = 2.5 rad from upright, cart moving)."""
    data = {
        "plant": {"name": "cart_pole", "params": {"b": 0.0}},
        "controller": {"name": "none"},
        "disturbance": {"kind": "none"},
        "simulation": {"t1": 3.0, "dt": dt, "x0": [0.0, 0.3, 2.5, 0.0], "solver": "rk4"},
    }
    scenario = sj.scenario_from_dict(data)
    system, params, x0, config = sj.build_closed_loop(scenario)
    sol = sj.simulate(system, {}, params, x0, config)
    states = np.asarray(sol.states)
    energy = np.asarray(CartPole.energy(states, params))
    momentum = np.asarray(CartPole.momentum(states, params))
    return (
        states,
        np.max(np.abs(energy - energy[0])) / abs(energy[0]),
        np.max(np.abs(momentum - momentum[0])) / abs(momentum[0]),
    )


@pytest.fixture(scope="module")
def free_cart_pole():
    return {dt: _free_cart_pole(dt) for dt in (2e-3, 1e-3)}


def test_cart_pole_conserves_energy_and_momentum(free_cart_pole):
    """Without force, friction or disturbance the cart-pole is a conservative Lagrangian
    system with a cyclic coordinate x: E and p_x = (M+m) v + m l cos(th) omega are constant
    (to rk4 accuracy, relative drift < 1e-8 at dt = 1e-3 over 3 s of a large swing)."""
    states, energy_drift, momentum_drift = free_cart_pole[1e-3]
    assert np.all(np.isfinite(states))
    assert np.ptp(states[:, 2]) > 1.0, "the swing must be large"
    assert energy_drift < 1e-8
    assert momentum_drift < 1e-8


def test_cart_pole_invariant_drift_is_fourth_order(free_cart_pole):
    """The drift of the invariants is rk4's global error: halving dt divides it by ~2^4."""
    _, e_coarse, p_coarse = free_cart_pole[2e-3]
    _, e_fine, p_fine = free_cart_pole[1e-3]
    assert 3.3 < math.log2(e_coarse / e_fine) < 5.0
    assert 3.3 < math.log2(p_coarse / p_fine) < 5.0


# --- reduced pendulum vs full cart-pole ---------------------------------------------------

_pendulum_rate = jax.jit(lambda x, u, p: InvertedPendulum().dynamics(0.0, x, u, p))
_cart_pole_rate = jax.jit(lambda x, u, p: CartPole().dynamics(0.0, x, u, p))


@PROPERTY
@given(
    theta=angles,
    omega=st.floats(-20, 20),
    u=st.floats(-50, 50),
    x=finite,
    v=st.floats(-20, 20),
    M=st.floats(0.2, 5.0),
    m=st.floats(0.01, 1.0),
    inertia=st.floats(1e-4, 0.05),
    l=st.floats(0.05, 1.0),
)
def test_reduced_pendulum_equals_cart_pole_theta_subsystem(
    theta, omega, u, x, v, M, m, inertia, l
):
    """For b = 0 the cart-pole's theta'' does not depend on the cart's position or velocity,
    and the 2-state pendulum reproduces it exactly for the same (theta, omega, u)."""
    pend = PendulumParams(M=M, m=m, I=inertia, l=l)
    cart = CartPoleParams(M=M, m=m, I=inertia, l=l, b=0.0)
    reduced = _pendulum_rate(jnp.array([theta, omega]), u, pend)
    full = _cart_pole_rate(jnp.array([x, v, theta, omega]), u, cart)
    assert float(reduced[0]) == omega and float(full[2]) == omega
    np.testing.assert_allclose(float(reduced[1]), float(full[3]), rtol=1e-12, atol=1e-12)


def test_reduced_pendulum_matches_thesis_formula():
    """theta'' = [(M+m) m g l sin th - m^2 l^2 th'^2 sin th cos th - m l cos th u] / D with
    D = (M+m)(I+ml^2) - m^2 l^2 cos^2 th (theta from upright), at a few hand-picked points."""
    p = PendulumParams()
    M, m, I, l, g = p.M, p.m, p.I, p.l, p.g
    for theta, omega, u in [(0.3, -1.2, 4.0), (2.0, 3.0, -7.5), (-1.0, 0.5, 0.0), (3.1, 0.0, 1.0)]:
        s, c = math.sin(theta), math.cos(theta)
        D = (M + m) * (I + m * l**2) - (m * l * c) ** 2
        expected = ((M + m) * m * g * l * s - (m * l * omega) ** 2 * s * c - m * l * c * u) / D
        got = float(_pendulum_rate(jnp.array([theta, omega]), u, p)[1])
        assert got == pytest.approx(expected, rel=1e-13, abs=1e-13)


# --- pendulum equilibria ------------------------------------------------------------------


@pytest.fixture(scope="module")
def free_pendulum():
    """Two free (u = 0) rollouts: a tiny tilt from upright and a 0.1 rad tilt from hanging."""
    data = {
        "plant": {"name": "inverted_pendulum"},
        "controller": {"name": "none"},
        "simulation": {"t1": 2.0, "dt": 1e-3, "x0": [1e-6, 0.0]},
    }
    scenario = sj.scenario_from_dict(data)
    system, params, _, config = sj.build_closed_loop(scenario)
    upright = sj.simulate(system, {}, params, [1e-6, 0.0], config)
    hanging = sj.simulate(system, {}, params, [math.pi - 0.1, 0.0], config)
    return params, upright, hanging


def test_upright_is_unstable(free_pendulum):
    """theta = 0 is a saddle: a 1e-6 rad tilt grows like cosh(lambda t) with
    lambda^2 = (M+m) m g l / ((M+m)(I+ml^2) - m^2 l^2), the linearisation at the top."""
    p, sol, _ = free_pendulum
    D0 = (p.M + p.m) * (p.I + p.m * p.l**2) - (p.m * p.l) ** 2
    lam = math.sqrt((p.M + p.m) * p.m * p.g * p.l / D0)
    ts, theta = np.asarray(sol.ts), np.asarray(sol.states)[:, 0]
    i = int(np.searchsorted(ts, 1.0))  # still linear: theta ~ 1e-4
    assert theta[i] == pytest.approx(1e-6 * math.cosh(lam * ts[i]), rel=1e-4)
    assert theta[-1] > 1e3 * 1e-6, "the perturbation must grow"


def test_hanging_is_stable(free_pendulum):
    """theta = pi is a centre: from pi - 0.1 the pendulum oscillates about pi within the
    initial amplitude, and the reduced model's first integral
    E = D(th) omega^2 / (2 (M+m)) + m g l cos th (the cart-pole energy at fixed momentum)
    stays constant."""
    p, _, sol = free_pendulum
    theta, omega = np.asarray(sol.states).T
    offset = theta - math.pi
    assert np.max(np.abs(offset)) <= 0.1 + 1e-9
    assert np.any(offset > 0.09) and np.any(offset < -0.09), "it must swing to both sides"
    D = (p.M + p.m) * (p.I + p.m * p.l**2) - (p.m * p.l * np.cos(theta)) ** 2
    energy = D * omega**2 / (2 * (p.M + p.m)) + p.m * p.g * p.l * np.cos(theta)
    assert np.max(np.abs(energy - energy[0])) < 1e-10 * abs(energy[0])


@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2])
def test_pendulum_input_gain_vanishes_at_horizontal(theta):
    """G = -m l cos(th) / D is zero with the pendulum horizontal (the cart cannot torque it);
    ``invert`` then divides by g_min with G's sign and stays finite."""
    plant, p = InvertedPendulum(), PendulumParams()
    x = jnp.array([theta, 0.7])
    F, G = plant.affine_terms(x, p)
    assert abs(float(G)) < 1e-15
    for target in (0.0, 5.0, -300.0):
        u = float(plant.invert(x, target, p))
        assert math.isfinite(u)
        assert abs(u) == pytest.approx(abs(target - float(F)) / p.g_min, rel=1e-12)
    # Just off the singularity the exact inverse is used again.
    x_off = jnp.array([theta - 0.3, 0.7])
    F, G = plant.affine_terms(x_off, p)
    assert float(plant.invert(x_off, 1.0, p)) == pytest.approx((1.0 - float(F)) / float(G))


# --- affine form of every plant -----------------------------------------------------------


@PROPERTY
@given(
    plant_name=st.sampled_from(["inverted_pendulum", "cart_pole", "van_der_pol"]),
    state=st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    u=st.floats(-20, 20),
    d=st.floats(-5, 5),
)
def test_affine_terms_reproduce_dynamics(plant_name, state, u, d):
    """y^(r) = F + G u + d (3.4): the affine terms the laws invert are the dynamics' own."""
    plant = {
        "inverted_pendulum": InvertedPendulum(),
        "cart_pole": CartPole(),
        "van_der_pol": VanDerPol(),
    }[plant_name]
    p = plant.default_params()
    x = jnp.asarray(state[: len(plant.state_names)])
    p = jax.tree.map(jnp.asarray, p)
    rate = _AFFINE_CHECK(plant, x, jnp.asarray(u), p, jnp.asarray(d))
    np.testing.assert_allclose(rate[0], rate[1], rtol=1e-12, atol=1e-12)


@eqx.filter_jit
def _AFFINE_CHECK(plant, x, u, p, d):
    F, G = plant.affine_terms(x, p)
    index = {"inverted_pendulum": 1, "cart_pole": 3, "van_der_pol": 1}[plant.name]
    return jnp.stack([plant.dynamics(0.0, x, u, p, d)[index], F + G * u + d])


# --- conical tank ---------------------------------------------------------------------------

_tank = ConicalTank()


@PROPERTY
@given(h=st.floats(0.0, 70.0), R=st.floats(5.0, 30.0), H=st.floats(20.0, 120.0))
def test_tank_volume_level_round_trip(h, R, H):
    """V = pi R^2 h^3 / (3 H^2) is a bijection of [0, H]: to_display(to_state(h)) = h, and
    to_state is that formula (to 1e-300 absolute: XLA flushes subnormal volumes to 0)."""
    p = _tank.default_params()._replace(R=R, H=H)
    V = _tank.to_state(jnp.array([h]), p)
    assert float(V[0]) == pytest.approx(math.pi * R**2 * h**3 / (3 * H**2), rel=1e-13, abs=1e-300)
    assert float(_tank.to_display(V, p)[0]) == pytest.approx(h, rel=1e-12, abs=1e-12)


@PROPERTY
@given(
    V=st.floats(0.0, 2e4, allow_subnormal=False),  # XLA flushes subnormals to zero
    R=st.floats(0.5, 2.0),
    H=st.floats(0.5, 2.0),
)
def test_tank_controller_reads_the_true_level_through_its_own_cone(V, R, H):
    """``observed_state``: the model's volume holds the true level under the model's
    geometry, and is the true volume, bit for bit, when the geometry is the true one."""
    true = _tank.default_params()
    model = true._replace(R=R * true.R, H=H * true.H)
    x = jnp.array([V])
    seen = _tank.observed_state(x, true, model)
    level = float(_tank.output(x, true))
    assert float(_tank.output(seen, model)) == pytest.approx(level, rel=1e-12, abs=1e-12)
    assert float(_tank.observed_state(x, true, true)[0]) == V


def test_tank_with_a_mismatched_cone_settles_at_the_true_set_point(run_scenario):
    """With the true cone 10 % wider (or 10 % shorter) than the controller's model, the PI
    law's integral still drives the *true* level to the set-point, and every recorded error
    is the set-point minus the true level."""
    for scale in ({"R": 1.1}, {"H": 0.9}):
        data = {
            "plant": {"name": "conical_tank", "params": {"F_in_max": 416.667}, "scale": scale},
            "controller": {
                "name": "pi_smc",
                "gains": {"Kp": 105.0, "Ki": 4.2, "k": 35.0, "ksc": 1.5},
            },
            "reference": {"kind": "constant", "value": 30.0},
            "simulation": {
                "t1": 150.0,
                "dt": 0.02,
                "x0": [10.0],
                "mode": "sampled",
                "sample_time": 0.02,
            },
        }
        _, _, sol = run_scenario(data)
        level = np.asarray(sol.states[:, 0])
        np.testing.assert_allclose(np.asarray(sol.e), 30.0 - level, rtol=0, atol=1e-9)
        assert abs(level[-1] - 30.0) < 1e-6, scale


def _tank_rate(V, u, p):
    return _tank.dynamics(0.0, jnp.stack([V]), u, p, 0.0)[0]


_tank_rate_jit = jax.jit(_tank_rate)
_tank_grad_u = jax.jit(jax.grad(_tank_rate, argnums=1))
_tank_grad_V = jax.jit(jax.grad(_tank_rate, argnums=0))


@pytest.mark.parametrize("V", [0.0, 1e-9, 250.0])
def test_tank_dynamics_and_gradients_finite_down_to_empty(V):
    """The volume form V' = F_in - k sqrt(h) is regular at an empty tank (unlike (5.7)):
    the rate and its derivatives with respect to u and V are finite at V = 0 and V > 0."""
    p = _tank.default_params()
    V = jnp.asarray(V)
    for u in (0.0, 30.0):
        assert math.isfinite(float(_tank_rate_jit(V, u, p)))
        assert math.isfinite(float(_tank_grad_u(V, jnp.asarray(u), p)))
        assert math.isfinite(float(_tank_grad_V(V, jnp.asarray(u), p)))
    # Inside the pump's range the inflow enters the volume balance one-to-one.
    assert float(_tank_grad_u(V, jnp.asarray(30.0), p)) == 1.0
    # The law's inverse u = A(h) y'* + k sqrt(h) is finite everywhere; at an empty tank it is
    # evaluated at the model floor (smcjax._spec.tank), so that it can fill the tank.
    u = _tank.invert(jnp.array([V]), 0.5, p)
    assert math.isfinite(float(u))
    if float(V) == 0.0:
        assert float(_tank_rate_jit(V, 0.0, p)) == 0.0
        assert float(u) > 0.0


class ConstantInflow(AbstractController):
    """Open loop with a constant pump command u = u0 (a test-only controller)."""

    name = "constant_inflow"
    gain_names = ("u0",)
    positive_gains = ()
    relative_degrees = (1, 2)
    default_gains = {}
    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, integral, gains):
        return sig.e

    def control(self, t, x, integral, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        return gains["u0"] + 0.0 * sig.e, sig.e


# (inflow u0 [cm^3/s], initial level [cm]): an empty tank without inflow, then inflows from
# 2 cm whose steady levels span the pump's range (the last one beyond F_in_max).
TANK_RUNS = np.array([[0.0, 0.0], [55.0, 2.0], [80.0, 2.0], [100.0, 2.0], [500.0, 2.0]])


@pytest.fixture(scope="module")
def open_loop_tank():
    """Traced 40 s open-loop rollouts of the tank under constant inflows (one vmapped call)."""
    p = _tank.default_params()
    system = sj.ClosedLoop(_tank, ConstantInflow(), ConstantReference(0.0), NoDisturbance())
    config = sj.SimulationConfig(t1=40.0, dt=0.01)
    runs = jnp.asarray(TANK_RUNS)
    sols = jax.jit(jax.vmap(lambda run: sj.rollout(system, {"u0": run[0]}, p, run[1:], config)))(
        runs
    )
    return p, sols


def test_empty_tank_stays_empty(open_loop_tank):
    """With no inflow an empty tank stays at h = 0 (no negative or NaN level appears)."""
    _, sols = open_loop_tank
    assert not bool(sols.diverged[0])
    assert np.all(np.asarray(sols.states[0]) == 0.0)
    assert np.all(np.asarray(sols.u[0]) == 0.0)


def test_tank_steady_level_under_constant_inflow(open_loop_tank):
    """A constant inflow u settles where it equals the outflow k sqrt(h): h = (u/k)^2, and a
    command above F_in_max is limited by the pump to (F_in_max/k)^2 = 4.08 cm."""
    p, sols = open_loop_tank
    final = np.asarray(sols.states)[1:, -1, 0]
    expected = (np.minimum(TANK_RUNS[1:, 0], p.F_in_max) / p.discharge) ** 2
    np.testing.assert_allclose(final, expected, rtol=1e-8)
    assert expected[-1] == pytest.approx(4.0812, abs=1e-4)
    assert np.max(np.asarray(sols.u)[-1]) == pytest.approx(p.F_in_max, rel=1e-15)


# --- DC-motor actuator --------------------------------------------------------------------


@PROPERTY
@given(state=st.lists(st.floats(-3, 3), min_size=4, max_size=4), volts=st.floats(-12, 12))
def test_motor_force_law(state, volts):
    """With ``motor=True`` u is the motor voltage and the cart force is
    F = alpha (V - Km Kg v / r_m), alpha = eta_g Kg eta_m Kt / (R_m r_m), with the documented
    IP02 constants Kt = Km = 0.00767, Kg = 3.71, r_m = 6.35e-3 m, R_m = 2.6 Ohm, eta = 1."""
    Kt = Km = 0.00767
    Kg, r_m, R_m = 3.71, 6.35e-3, 2.6
    alpha = Kg * Kt / (R_m * r_m)
    x = jnp.asarray(state)
    force = alpha * (volts - Km * Kg * state[1] / r_m)
    rates = _MOTOR_CHECK(x, volts, force)
    np.testing.assert_allclose(rates[0], rates[1], rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(rates[2], rates[0][3], rtol=1e-11, atol=1e-9)


@jax.jit
def _MOTOR_CHECK(x, volts, force):
    p = CartPoleParams()
    motor = CartPole(motor=True)
    with_motor = motor.dynamics(0.0, x, volts, p)
    with_force = CartPole().dynamics(0.0, x, force, p)
    F, G = motor.affine_terms(x, p)
    return with_motor, with_force, F + G * volts


# --- Van der Pol --------------------------------------------------------------------------


@PROPERTY
@given(
    x1=st.floats(-5, 5),
    x2=st.floats(-5, 5),
    u=st.floats(-50, 50),
    d=st.floats(-10, 10),
    a=st.floats(0.1, 5),
    mu=st.floats(0.0, 5),
    b=st.floats(0.1, 3),
)
def test_van_der_pol_equation(x1, x2, u, d, a, mu, b):
    """(2.47): x1' = x2, x2' = -a x1 + mu (1 - x1^2) x2 + b u, plus the disturbance."""
    rate = _VDP_RATE(jnp.array([x1, x2]), u, VanDerPolParams(a=a, mu=mu, b=b), d)
    assert float(rate[0]) == x2
    expected = -a * x1 + mu * (1 - x1**2) * x2 + b * u + d
    assert float(rate[1]) == pytest.approx(expected, rel=1e-12, abs=1e-10)


_VDP_RATE = jax.jit(lambda x, u, p, d: VanDerPol().dynamics(0.0, x, u, p, d))


# --- scenario parameters ------------------------------------------------------------------


def test_plant_scale_multiplies_parameters():
    """``[plant] scale = {m = 1.1}`` multiplies the (possibly overridden) parameter: the
    mismatched true plant of a robustness study; ``build(scale=...)`` composes with it."""
    base = {
        "plant": {"name": "inverted_pendulum", "scale": {"m": 1.1}},
        "controller": {"name": "none"},
        "simulation": {"t1": 0.1, "dt": 0.01},
    }
    _, params, _, _ = sj.build_closed_loop(sj.scenario_from_dict(base))
    assert params.m == pytest.approx(0.1 * 1.1, rel=1e-15)
    assert params.M == 1.0 and params.l == 0.3
    base["plant"]["params"] = {"m": 0.2}
    scenario = sj.scenario_from_dict(base)
    assert sj.build_closed_loop(scenario)[1].m == pytest.approx(0.22, rel=1e-15)
    scaled = sj.build_closed_loop(scenario, scale={"l": 2.0})[1]
    assert scaled.m == pytest.approx(0.22, rel=1e-15) and scaled.l == pytest.approx(0.6)


@PROPERTY
@given(
    V=st.floats(1e-3, 2e5),
    R=st.floats(5.0, 30.0),
    H=st.floats(20.0, 120.0),
    target=st.floats(-10.0, 10.0),
)
def test_tank_prepared_parameters_give_the_same_terms(V, R, H, target):
    """``prepare`` adds the geometry's factors once per rollout; every term computed from
    the prepared parameters equals the one from the plain ones (the factors are the same
    expressions), and preparing twice changes nothing."""
    plain = _tank.default_params()._replace(R=R, H=H, leak=3.0)
    prepared = _tank.prepare(plain)
    assert _tank.prepare(prepared) is prepared
    assert prepared[:6] == tuple(plain)
    x = jnp.array([V])

    def terms(p):
        return (
            _tank.dynamics(150.0, x, 40.0, p, 0.5),
            *_tank.affine_terms(x, p),
            _tank.invert(x, target, p),
            _tank.output(x, p),
            _tank.to_state(jnp.array([H / 3.0]), p),
            _tank.model_params(p).leak,
        )

    for a, b in zip(terms(prepared), terms(plain), strict=True):
        np.testing.assert_array_equal(a, b)


# --- ControlAffine's prepare -----------------------------------------------------------------


class _ArmParams(NamedTuple):
    J: float = 0.02
    b: float = 0.3


class _ArmTerms(NamedTuple):
    damping: float
    inverse_inertia: float


def _arm_terms(p):
    return _ArmTerms(p.b / p.J, 1.0 / p.J)


def test_control_affine_prepare_feeds_its_coefficients_in_and_out_of_a_rollout():
    """``prepare``: the terms see ``prepare(p)`` whether they get the plain parameters (the
    identification, a check) or the rollout's prepared ones, and a rollout equals the same
    plant written with the coefficients inline."""
    from smcjax.plants import ControlAffine

    seen = []

    def prepared_terms(x, c):
        seen.append(type(c))
        return -(c.damping * x[1] + jnp.sin(x[0])), c.inverse_inertia

    def inline_terms(x, p):
        return -(p.b / p.J * x[1] + jnp.sin(x[0])), 1.0 / p.J

    common = dict(name="arm", states=("theta", "omega"), params=_ArmParams(), x0=(0.1, 0.0))
    prepared = ControlAffine(prepared_terms, prepare=_arm_terms, **common)
    inline = ControlAffine(inline_terms, **common)
    p = _ArmParams()
    assert prepared.prepare(prepared.prepare(p)) == prepared.prepare(p)
    assert inline.prepare(p) is p
    x = jnp.array([0.3, -0.2])
    for params in (p, prepared.prepare(p)):
        np.testing.assert_array_equal(
            prepared.dynamics(0.0, x, 2.0, params, 0.1), inline.dynamics(0.0, x, 2.0, p, 0.1)
        )
    assert set(seen) == {_ArmTerms}

    def rollout(plant):
        system = sj.ClosedLoop(
            plant,
            sj.control.SMC(switching="tanh"),
            ConstantReference(1.0),
            NoDisturbance(),
        )
        config = sj.SimulationConfig(t1=1.0, dt=0.01)
        return sj.simulate(system, {"lam": 5.0, "k": 2.0, "eps": 1.0}, p, (0.1, 0.0), config)

    a, b = rollout(prepared), rollout(inline)
    np.testing.assert_allclose(a.states, b.states, rtol=1e-13, atol=1e-15)
    assert float(a.metrics["ise"]) == pytest.approx(float(b.metrics["ise"]), rel=1e-13)


def test_control_affine_refuses_a_prepare_that_is_not_a_function():
    from smcjax.plants import ControlAffine

    with pytest.raises(sj.ConfigError, match="prepare must be a function"):
        ControlAffine(
            lambda x, p: (0.0, 1.0), name="arm", states=("y",), params=_ArmParams(), x0=(0.0,),
            prepare=3,
        )  # fmt: skip
