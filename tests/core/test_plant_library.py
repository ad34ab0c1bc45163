"""The plant library beyond the thesis (docs/derivations.md, "The plant library"): each plant
against an independent SciPy model and the invariants its physics gives.

Each reference right-hand side is written here from the equations alone, in NumPy, with its
own copy of the example's law (no smcjax function is called); SciPy's DOP853 (rtol 1e-10,
atol 1e-12) integrates it and smcjax's RK4 trace at the example's dt must agree at the grid
points to 1e-6 relative, each state column against its own scale (max |x_i| over the run:
the levitated ball's gap is 1e-2 m, where an absolute 1e-6 would be 1e-4 relative).
"""

import math
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import smcjax as sj
from smcjax._sim.solvers import rk4_step
from smcjax._spec.errors import ConfigError
from smcjax.plants import BallAndBeam, DoubleIntegrator, MagneticLevitation, OverheadCrane

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
TOL = 1e-6


def example(stem: str, t1: float) -> dict:
    """The example scenario's document with a shorter horizon."""
    data = tomllib.loads((EXAMPLES / f"{stem}.toml").read_text())
    data["simulation"]["t1"] = t1
    return data


def dop853_on_grid(rhs, z0, t1: float, dt: float, rtol=1e-10, atol=1e-12):
    ts = np.arange(int(round(t1 / dt)) + 1) * dt
    sol = solve_ivp(rhs, (0.0, t1), z0, method="DOP853", rtol=rtol, atol=atol, t_eval=ts)
    assert sol.success
    return sol.y.T


def smcjax_states(data: dict):
    scenario = sj.scenario_from_dict(data)
    system, params, x0, config = sj.build_closed_loop(scenario)
    sol = sj.simulate(system, scenario.controller.gains, params, x0, config)
    assert not bool(sol.diverged)
    return np.asarray(sol.states), np.asarray(sol.u)


def assert_relative(got, expected):
    """|got - expected| <= TOL max|expected| per column."""
    scale = np.max(np.abs(expected), axis=0)
    assert np.all(scale > 0)
    worst = np.max(np.abs(got - expected), axis=0) / scale
    assert np.all(worst < TOL), worst


def smc_target(lam, k, eps, phi, e, de, rdd):
    """s = e' + lam e, s' = -k s - eps tanh(s/phi): the demanded y''."""
    s = de + lam * e
    return rdd + lam * de + k * s + eps * np.tanh(s / phi)


# --- double integrator --------------------------------------------------------------------


def test_double_integrator_matches_scipy():
    data = example("double_integrator_smc", 1.5)
    g, ctl = data["controller"]["gains"], data["controller"]
    m = 1.0

    def rhs(t, z):
        y, v = z
        r, rd, rdd = 0.5 * math.sin(2 * t), math.cos(2 * t), -2.0 * math.sin(2 * t)
        target = smc_target(g["lam"], g["k"], g["eps"], ctl["boundary"], r - y, rd - v, rdd)
        u = m * target  # y'' = u / m: the exact inverse
        return [v, u / m + 2.0 * math.sin(3 * t)]

    ref = dop853_on_grid(rhs, data["simulation"]["x0"], 1.5, data["simulation"]["dt"])
    got, _ = smcjax_states(data)
    assert_relative(got, ref)


@settings(max_examples=10, deadline=None, database=None, derandomize=True)
@given(
    y0=st.floats(-2.0, 2.0),
    v0=st.floats(-2.0, 2.0),
    a=st.floats(-3.0, 3.0),
    b=st.floats(-3.0, 3.0),
    c=st.floats(-3.0, 3.0),
    m=st.floats(0.5, 4.0),
)
def test_double_integrator_is_exact_under_rk4_for_a_quadratic_input(y0, v0, a, b, c, m):
    """u(t) = m (a + b t + c t^2): y = y0 + v0 t + a t^2/2 + b t^3/6 + c t^4/12, a quartic,
    which the RK4 step smcjax's rollout takes integrates exactly (its error is in y^(5))."""
    plant = DoubleIntegrator()
    params = plant.default_params()._replace(m=m)
    dt, n = 0.05, 20

    def field(t, z):
        return plant.dynamics(t, z, m * (a + b * t + c * t * t), params)

    z, t = jnp.array([y0, v0]), 0.0
    ys = [y0]
    for step in range(n):
        t = step * dt
        z = rk4_step(field, t, z, dt, field(t, z))
        ys.append(float(z[0]))
    ts = np.arange(n + 1) * dt
    expected = y0 + v0 * ts + a * ts**2 / 2 + b * ts**3 / 6 + c * ts**4 / 12
    np.testing.assert_allclose(ys, expected, rtol=0, atol=1e-12)


# --- magnetic levitation ------------------------------------------------------------------

LEVITATION = {"m": 0.05, "c": 1e-4, "a": 0.0, "b": 0.0, "g": 9.81}


def test_magnetic_levitation_matches_scipy():
    """m x'' = m g - c u / x^2 (Wong 1986), u = i^2 >= 0, under the example's SMC and load.

    At dt = 2.5e-4: the example's boundary layer puts a closed-loop pole near
    -(k + eps/phi) = -1010 1/s, where RK4 at the example's 1e-3 is 3e-5 off in v (truncation:
    it falls 256 times at a quarter of the step). The reference at rtol 1e-13, atol 1e-16."""
    data = example("magnetic_levitation_smc", 0.5)
    data["simulation"]["dt"] = 2.5e-4
    g, ctl = data["controller"]["gains"], data["controller"]
    p = LEVITATION

    def rhs(t, z):
        x, v = z
        F, G = p["g"], -p["c"] / (p["m"] * x * x)
        target = smc_target(g["lam"], g["k"], g["eps"], ctl["boundary"], 0.01 - x, -v, 0.0)
        u = max((target - F) / G, 0.0)
        return [v, F + G * u + 1.0]

    # The gap is 1e-2 m: DOP853's default atol 1e-12 is then 1e-6 of v's scale, too loose.
    ref = dop853_on_grid(
        rhs, data["simulation"]["x0"], 0.5, data["simulation"]["dt"], 1e-13, 1e-16
    )
    got, u = smcjax_states(data)
    assert_relative(got, ref)
    assert abs(ref[-1, 0] - 0.01) < 1e-4, "the ball is lifted to the 10 mm gap"


def test_magnetic_levitation_is_held_by_its_equilibrium_current():
    """At rest at any gap, the input the law inverts for x'' = 0 is u = m g (a + x)^2 / c,
    the weight balanced by the coil's pull; and the coil cannot push (u >= 0)."""
    plant = MagneticLevitation()
    p = plant.default_params()._replace(a=0.002)
    for gap in (0.005, 0.01, 0.02):
        u = float(plant.invert(jnp.array([gap, 0.0]), 0.0, p))
        assert u == pytest.approx(p.m * p.g * (p.a + gap) ** 2 / p.c, rel=1e-14)
        rate = plant.dynamics(0.0, jnp.array([gap, 0.0]), u, p)
        assert abs(float(rate[1])) < 1e-12
    lo, hi = plant.input_bounds(p)
    assert float(lo) == 0.0 and math.isinf(float(hi))


@settings(max_examples=20, deadline=None, database=None, derandomize=True)
@given(
    name=st.sampled_from(["m", "c", "g", "a", "b"]),
    value=st.floats(-1e3, -1e-9) | st.just(0.0),
)
def test_magnetic_levitation_refuses_unphysical_parameters(name, value):
    """A zero or negative mass, coil constant or gravity, a negative length scale or friction:
    one line naming the parameter."""
    if name in ("a", "b") and value == 0.0:
        return  # zero is allowed for these (non-negative)
    data = example("magnetic_levitation_smc", 0.1)
    data["plant"]["params"] = {name: value}
    with pytest.raises(ConfigError) as info:
        sj.scenario_from_dict(data)
    message = str(info.value)
    assert "\n" not in message and name in message


@settings(max_examples=20, deadline=None, database=None, derandomize=True)
@given(gap=st.floats(-1.0, 0.0))
def test_magnetic_levitation_refuses_a_ball_at_or_above_the_coil(gap):
    data = example("magnetic_levitation_smc", 0.1)
    data["simulation"]["x0"] = [gap, 0.0]
    with pytest.raises(ConfigError) as info:
        sj.scenario_from_dict(data)
    message = str(info.value)
    assert "\n" not in message and "gap" in message and "simulation.x0" in message


def test_magnetic_levitation_bad_gap_exits_2(cli, tmp_path):
    scenario = tmp_path / "s.toml"
    text = (EXAMPLES / "magnetic_levitation_smc.toml").read_text()
    scenario.write_text(text.replace("x0 = [0.012, 0.0]", "x0 = [-0.01, 0.0]"))
    done = cli("check", scenario)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "gap" in lines[0]


# --- ball and beam ------------------------------------------------------------------------

B_BEAM, G_EARTH, G_MIN_BEAM = 5.0 / 7.0, 9.81, 0.5


def hosm4_target(k, lam, e):
    """Levant's quasi-continuous 4-sliding law, betas (0.5, 1, 3), on (e, e'/lam, ...)."""
    s = [e[i] / lam**i for i in range(4)]
    size, ratio = abs(s[0]), np.sign(s[0])
    for i, beta in zip((1, 2, 3), (0.5, 1.0, 3.0), strict=True):
        term = beta * size ** ((4 - i) / (5 - i))
        size = abs(s[i]) + term
        ratio = (s[i] + term * ratio) / size
    return k * ratio  # e'''' = -k Psi: y''''* = y_d'''' + k Psi


def test_ball_and_beam_matches_scipy():
    """Hauser-Sastry-Kokotovic's model with its centrifugal term, under hosm on the
    approximate model, over the reaching transient (where Levant's ratio is smooth: its
    4-sliding set, where it is not, is reached after about 1 s)."""
    data = example("ball_and_beam_hosm", 0.6)
    gains = data["controller"]["gains"]
    Bg = B_BEAM * G_EARTH

    def rhs(t, z):
        r, v, theta, omega = z
        e = (-r, -v, Bg * math.sin(theta), Bg * math.cos(theta) * omega)
        F, G = Bg * math.sin(theta) * omega**2, -Bg * math.cos(theta)
        u = (hosm4_target(gains["k"], gains["lam"], e) - F) / G
        u = min(max(u, -50.0), 50.0)
        return [v, B_BEAM * (r * omega**2 - G_EARTH * math.sin(theta)), omega,
                u + 0.5 * math.sin(t) / G]  # fmt: skip

    ref = dop853_on_grid(rhs, data["simulation"]["x0"], 0.6, data["simulation"]["dt"])
    got, _ = smcjax_states(data)
    assert_relative(got, ref)


def test_ball_and_beam_hosm_brings_the_ball_to_the_pivot():
    """The example: the ball at the pivot to 1e-9 m after 5 s, the beam within 0.05 rad."""
    data = example("ball_and_beam_hosm", 8.0)
    got, _ = smcjax_states(data)
    t = np.arange(got.shape[0]) * data["simulation"]["dt"]
    assert np.max(np.abs(got[t > 5.0, 0])) < 1e-9
    assert np.max(np.abs(got[:, 2])) < 0.05


def test_ball_and_beam_affine_terms_are_the_approximate_models_fourth_derivative():
    """Along the dynamics, d/dt of the chain's y''' = -B g cos(theta) theta' is F + G u + d:
    the affine terms the law inverts are the approximate model's own (the centrifugal term
    enters y'' only), and each chain element is the derivative of the one before save
    y'' = v', which the neglected B r theta'^2 separates."""
    plant = BallAndBeam()
    p = plant.default_params()
    x = jnp.array([0.3, -0.2, 0.1, 0.4])
    u, d = 1.3, 0.2
    rate = plant.dynamics(0.0, x, u, p, d)
    chain = [lambda x, i=i: plant.output_derivatives(x, p)[i] for i in range(4)]
    rates = [float(jax.jvp(f, (x,), (rate,))[1]) for f in chain]
    F, G = plant.affine_terms(x, p)
    assert rates[3] == pytest.approx(float(F + G * u + d), rel=1e-12)
    assert rates[2] == pytest.approx(float(chain[3](x)), rel=1e-12)
    assert rates[0] == pytest.approx(float(chain[1](x)), rel=1e-12)
    centrifugal = B_BEAM * 0.3 * 0.4**2
    assert rates[1] - float(chain[2](x)) == pytest.approx(centrifugal, rel=1e-12)


# --- overhead crane and hierarchical SMC ----------------------------------------------------

CRANE = {"M": 1.0, "m": 0.5, "l": 1.0, "g": 9.81}


def crane_accelerations(theta, omega, force, p=CRANE):
    """Lagrange's equations of cart and load solved as a 2x2 linear system (not the plant's
    closed form): [[M + m, m l cos], [cos, l]] (x'', theta'') = (u + m l omega^2 sin, -g sin)."""
    M, m, l, g = p["M"], p["m"], p["l"], p["g"]
    s, c = math.sin(theta), math.cos(theta)
    mass = np.array([[M + m, m * l * c], [c, l]])
    return np.linalg.solve(mass, np.array([force + m * l * omega**2 * s, -g * s]))


def test_overhead_crane_hierarchical_smc_matches_scipy():
    data = example("overhead_crane_hierarchical_smc", 3.0)
    g, phi = data["controller"]["gains"], data["controller"]["boundary"]

    def rhs(t, z):
        x, v, theta, omega = z
        f1, f2 = crane_accelerations(theta, omega, 0.0)
        b1, b2 = crane_accelerations(theta, omega, 1.0) - np.array([f1, f2])
        e1, de1, e2, de2 = 1.0 - x, -v, -theta, -omega
        S = g["a"] * (de1 + g["c1"] * e1) + de2 + g["c2"] * e2
        drift = g["a"] * (g["c1"] * de1 - f1) + g["c2"] * de2 - f2
        u = (drift + g["k"] * S + g["eta"] * math.tanh(S / phi)) / (g["a"] * b1 + b2)
        xa, ta = crane_accelerations(theta, omega, u)
        return [v, xa, omega, ta]

    ref = dop853_on_grid(rhs, data["simulation"]["x0"], 3.0, data["simulation"]["dt"])
    got, _ = smcjax_states(data)
    assert_relative(got, ref)


def test_overhead_crane_moves_its_cart_1_m_and_stills_the_load():
    """The issue's goal: the cart 1 m along, the load's swing below 0.02 rad at 10 s."""
    data = example("overhead_crane_hierarchical_smc", 10.0)
    got, _ = smcjax_states(data)
    assert abs(got[-1, 0] - 1.0) < 1e-3
    assert abs(got[-1, 2]) < 0.02
    assert np.max(np.abs(got[:, 2])) > 0.1, "the load swings on the way"


def test_unforced_frictionless_crane_conserves_energy():
    """u = d = 0 from a 0.5 rad swing with the cart moving: RK4 at dt = 1e-3 holds the energy
    (kinetic + the load's potential) to 1e-8 relative over 10 s."""
    data = {
        "plant": {"name": "overhead_crane"},
        "controller": {"name": "none"},
        "simulation": {"t1": 10.0, "dt": 1e-3, "x0": [0.0, 0.3, 0.5, -0.2], "solver": "rk4"},
    }
    got, _ = smcjax_states(data)
    plant = OverheadCrane()
    p = plant.default_params()
    energy = np.asarray(jax.vmap(lambda x: plant.energy(x, p))(jnp.asarray(got)))
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-8
    # and the horizontal momentum (M + m) v + m l omega cos(theta), with no horizontal force
    momentum = 1.5 * got[:, 1] + 0.5 * got[:, 3] * np.cos(got[:, 2])
    assert np.max(np.abs(momentum - momentum[0])) < 1e-8 * abs(momentum[0])


NO_SUBSYSTEMS = ["inverted_pendulum", "van_der_pol", "double_integrator", "dc_motor_lag"]


@settings(max_examples=12, deadline=None, database=None, derandomize=True)
@given(plant=st.sampled_from(NO_SUBSYSTEMS + ["magnetic_levitation", "cart_pole"]))
def test_hierarchical_smc_refuses_a_plant_without_subsystems(plant):
    data = example("overhead_crane_hierarchical_smc", 0.1)
    data["plant"] = {"name": plant}
    data["simulation"].pop("x0")
    with pytest.raises(ConfigError) as info:
        sj.scenario_from_dict(data)
    message = str(info.value)
    assert "\n" not in message and "subsystems" in message and plant in message


def test_hierarchical_smc_on_a_plant_without_subsystems_exits_2(cli, tmp_path):
    scenario = tmp_path / "s.toml"
    text = (EXAMPLES / "overhead_crane_hierarchical_smc.toml").read_text()
    text = text.replace('name = "overhead_crane"', 'name = "cart_pole"')
    scenario.write_text(text)
    done = cli("check", scenario)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "declares none" in lines[0]


# Each new plant's example and the parameters that must be positive / non-negative.
RULED = {
    "overhead_crane_hierarchical_smc": (("M", "m", "l", "g"), ()),
    "ball_and_beam_hosm": (("B", "g", "g_min"), ()),
    "dc_motor_position": (("J", "K", "R"), ("b", "mgl")),
    "double_integrator_smc": (("m",), ()),
}


@settings(max_examples=40, deadline=None, database=None, derandomize=True)
@given(data=st.data(), stem=st.sampled_from(sorted(RULED)))
def test_new_plants_refuse_unphysical_parameters(data, stem):
    """A positive parameter at or below zero, a non-negative one below it, or any of them not
    finite: one line naming the parameter."""
    positive, non_negative = RULED[stem]
    name = data.draw(st.sampled_from(positive + non_negative))
    bad = st.floats(-1e6, -1e-12) | st.sampled_from([math.inf, -math.inf, math.nan])
    value = data.draw(bad | st.just(0.0) if name in positive else bad)
    document = example(stem, 0.1)
    document["plant"]["params"] = {name: value}
    with pytest.raises(ConfigError) as info:
        sj.scenario_from_dict(document)
    message = str(info.value)
    assert "\n" not in message and name in message


# --- DC motor (the user-plant example, built in) --------------------------------------------


def test_dc_motor_matches_scipy():
    """J theta'' = -b theta' + K (u - K theta')/R - mgl sin(theta), the example's SMC, d = -3."""
    data = example("dc_motor_position", 1.0)
    g, phi = data["controller"]["gains"], data["controller"]["boundary"]
    J, b, K, R, mgl = 0.01, 0.1, 0.05, 1.0, 0.05

    def rhs(t, z):
        theta, omega = z
        F = (-b * omega - K * K * omega / R - mgl * math.sin(theta)) / J
        G = K / (J * R)
        u = (smc_target(g["lam"], g["k"], g["eps"], phi, 1.0 - theta, -omega, 0.0) - F) / G
        return [omega, F + G * u - 3.0]

    ref = dop853_on_grid(rhs, data["simulation"]["x0"], 1.0, data["simulation"]["dt"])
    got, _ = smcjax_states(data)
    assert_relative(got, ref)


def test_built_in_dc_motor_gives_the_user_plants_numbers():
    """dc_motor_position.toml (the built-in) and dc_motor_user_plant.toml (examples/dc_motor.py,
    ControlAffine) are the same scenario: the same costs for any gains, to rounding."""
    vectors = jnp.array([[8.0, 10.0, 2.0], [3.0, 25.0, 0.5], [20.0, 2.0, 6.0]])
    costs = []
    for stem in ("dc_motor_position", "dc_motor_user_plant"):
        scenario = sj.load_scenario(EXAMPLES / f"{stem}.toml").replace(t1=0.5)
        costs.append(np.asarray(sj.swarm_cost(scenario)(vectors)))
    np.testing.assert_allclose(costs[0], costs[1], rtol=1e-14, atol=0)
