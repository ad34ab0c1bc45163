"""The defining property of every sliding-mode law: with an exact model, no disturbance and no
actuator limit, the closed-loop sliding variable obeys the chosen reaching law.

s' (or s'', or e'' for the blended law) is computed from the simulated trajectory by central
finite differences and compared with the law evaluated on the trajectory. Agreement is
limited by the solver (rk4, dt = 1e-3) and by the O(dt^2) differencing, so it is checked
relative to the size of the terms, away from the kinks of |s|^alpha and sat at s = 0.
"""

import importlib.util
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax import sliding

DT = 1e-3

# The relative-degree-2 plants every law is checked on: a plant added here (a user's plant
# included: any registered name with an x0 and a reference) is checked by every test below.
PLANTS = {
    "inverted_pendulum": {"x0": [0.3, -0.5], "ref": {"kind": "constant", "value": 0.0}},
    "cart_pole": {"x0": [0.0, 0.2, 0.3, -0.5], "ref": {"kind": "constant", "value": 0.0}},
    "van_der_pol": {
        "x0": [0.2, 0.0],
        "ref": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
    },
    # A user's plant: examples/dc_motor.py, written with ControlAffine, registered below.
    "my_dc_motor": {
        "x0": [1.2, -2.0],
        "ref": {"kind": "sine", "amplitude": 0.5, "omega": 1.0},
    },
}


def _register_user_plant():
    path = Path(__file__).resolve().parents[2] / "examples" / "dc_motor.py"
    spec = importlib.util.spec_from_file_location("dc_motor_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sj.register_plant(module.plant)


_register_user_plant()

# Gains chosen so that s stays away from 0 for a while (the kinks) yet converges.
FIRST_ORDER = {
    "smc": {"lam": 5.0, "k": 3.0, "eps": 0.5},
    "pid_smc_eq": {"Kp": 10.0, "Ki": 4.0, "Kd": 0.8, "eps": 2.0},
    "pid_smc": {"Kp": 10.0, "Ki": 4.0, "Kd": 0.8, "k": 3.0, "ksc": 1.5},
}


def scenario(plant, controller, gains, switching="sat", t1=1.0, alpha=0.5, **extra):
    spec = PLANTS[plant]
    return sj.scenario_from_dict(
        {
            "plant": {"name": plant},
            "controller": {
                "name": controller,
                "gains": gains,
                "alpha": alpha,
                "switching": switching,
                "boundary": 0.05,
                **extra,
            },
            "reference": spec["ref"],
            "disturbance": {"kind": "none"},
            "simulation": {"t1": t1, "dt": DT, "x0": spec["x0"], "solver": "rk4"},
        }
    )


def run(sc):
    system, params, x0, config = sj.build_closed_loop(sc)
    sol = sj.simulate(system, sc.controller.gains, params, x0, config)
    assert not bool(sol.diverged)
    return system, sol


def central(v):
    """Five-point first derivative at v[2:-2], O(dt^4)."""
    return (-v[4:] + 8 * v[3:-1] - 8 * v[1:-3] + v[:-4]) / (12 * DT)


def second(v):
    """Five-point second derivative at v[2:-2], O(dt^4)."""
    return (-v[4:] + 16 * v[3:-1] - 30 * v[2:-2] + 16 * v[1:-3] - v[:-4]) / (12 * DT**2)


def law_first_order(controller, gains, s, switching, alpha=0.5):
    sw = sliding.switching_function(switching)(jnp.asarray(s), 0.05)
    if controller == "smc":
        return np.asarray(sliding.exponential(s, sw, gains["eps"], gains["k"]))
    if controller == "pid_smc_eq":
        return np.asarray(sliding.constant_rate(sw, gains["eps"]))
    return np.asarray(sliding.power_rate_exponential(s, sw, gains["k"], gains["ksc"], alpha))


def assert_matches(measured, predicted, mask):
    scale = np.max(np.abs(predicted[mask])) + 1e-12
    err = np.max(np.abs(measured[mask] - predicted[mask]))
    assert err <= 1e-5 * scale, f"max error {err:.3e} vs scale {scale:.3e}"


CASES = [(plant, controller, "sat") for plant in PLANTS for controller in FIRST_ORDER] + [
    ("van_der_pol", controller, switching)
    for controller in FIRST_ORDER
    for switching in ("tanh", "sign")
]


@pytest.mark.parametrize(("plant", "controller", "switching"), CASES)
def test_first_order_laws_follow_their_reaching_law(plant, controller, switching):
    """s' along the trajectory equals the law (2.22), (2.23) or (3.16) at s."""
    gains = FIRST_ORDER[controller]
    _, sol = run(scenario(plant, controller, gains, switching))
    s = np.asarray(sol.s)
    measured = central(s)
    predicted = law_first_order(controller, gains, s[2:-2], switching)
    # Away from s = 0, where |s|^alpha, sat and sign have kinks that differencing can't resolve.
    mask = np.abs(s[2:-2]) > 0.1 if switching == "sign" else np.abs(s[2:-2]) > 0.06
    if switching == "sign":
        # With sign the law is discontinuous at s = 0; before first reaching it is smooth.
        near_zero = np.flatnonzero(np.abs(s) < 0.1)
        first_zero = near_zero[0] if near_zero.size else s.size
        mask &= np.arange(mask.size) < max(first_zero - 2, 1)
    assert mask.sum() > 50
    assert_matches(measured, predicted, mask)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_power_rate_exponential_reaches_in_finite_time(plant):
    """With alpha < 1 and ksc > 0 the surface reaches |s| <= phi, then stays near 0."""
    _, sol = run(scenario(plant, "pid_smc", FIRST_ORDER["pid_smc"], t1=3.0))
    reach = float(sol.metrics["reaching_time"])
    assert np.isfinite(reach) and reach < 3.0
    s = np.asarray(sol.s)
    assert np.all(np.abs(s[int(reach / DT) + 10 :]) <= 0.05 + 1e-9)


def test_tank_pi_smc_follows_its_reaching_law():
    """On the tank (relative degree 1) the PI surface obeys (3.16) through (5.9)."""
    gains = {"Kp": 2.0, "Ki": 0.5, "k": 0.5, "ksc": 0.5}
    sc = sj.scenario_from_dict(
        {
            "plant": {"name": "conical_tank", "params": {"F_in_max": 416.6667}},
            "controller": {"name": "pi_smc", "gains": gains, "boundary": 0.5},
            "reference": {"kind": "constant", "value": 30.0},
            "simulation": {"t1": 4.0, "dt": DT, "x0": [28.0]},
        }
    )
    # Drop the plant's own inflow limits: the identity holds for the unsaturated law.
    system, params, x0, config = sj.build_closed_loop(sc)
    params = params._replace(F_in_max=1e9)
    sol = sj.simulate(system, sc.controller.gains, params, x0, config)
    s = np.asarray(sol.s)
    predicted = law_first_order("pid_smc", gains, s[2:-2], "sat")
    mask = np.abs(s[2:-2]) > 0.6
    assert mask.sum() > 50
    assert_matches(central(s), predicted, mask)


SECOND_ORDER = {"Kp": 2.0, "Ki": 3.0, "k1": 6.0, "k2": 9.0, "eps1": 0.5, "eps2": 0.5}


@pytest.mark.parametrize("plant", list(PLANTS))
def test_pi_2smc_follows_the_second_order_law(plant):
    """s'' along the trajectory equals (4.12) with sign(s') in place of sign|s'|."""
    _, sol = run(scenario(plant, "pi_2smc", SECOND_ORDER, "tanh", t1=1.0, alpha=1.5))
    s = np.asarray(sol.s)
    ds = central(s)
    g = SECOND_ORDER
    sw = sliding.switching_function("tanh")
    predicted = np.asarray(
        sliding.second_order(
            s[2:-2],
            ds,
            sw(ds * 0 + s[2:-2], 0.05),
            sw(ds, 0.05),
            g["k1"],
            g["k2"],
            g["eps1"],
            g["eps2"],
            1.5,
        )
    )
    mask = np.ones_like(s[2:-2], dtype=bool)
    mask[:3] = False
    assert_matches(second(s), predicted, mask)


@pytest.mark.parametrize("blend", [0.0, 0.5, 1.0])
def test_pi_2smc_pd_blends_the_two_demands(blend):
    """e'' = (1 - blend) e''_pi + blend e''_pd, each from its own reaching law."""
    gains = {**SECOND_ORDER, "c": 4.0}
    sc = scenario("van_der_pol", "pi_2smc_pd", gains, "tanh", t1=1.0, alpha=1.5, blend=blend)
    _, sol = run(sc)
    t = np.asarray(sol.ts)
    e = np.asarray(sol.e)
    x2 = np.asarray(sol.states)[:, 1]
    de = 0.1 * np.cos(t) - x2
    integral = np.asarray(sol.controller_state)[:, 0]
    sw = sliding.switching_function("tanh")
    s = gains["Kp"] * e + gains["Ki"] * integral
    ds = gains["Kp"] * de + gains["Ki"] * e
    law_pi = sliding.second_order(
        s,
        ds,
        sw(s, 0.05),
        sw(ds, 0.05),
        gains["k1"],
        gains["k2"],
        gains["eps1"],
        gains["eps2"],
        1.5,
    )
    dde_pi = (np.asarray(law_pi) - gains["Ki"] * de) / gains["Kp"]
    s_pd = gains["c"] * e + de
    dde_pd = (
        np.asarray(sliding.first_order_pd(s_pd, sw(s_pd, 0.05), gains["k1"], gains["eps1"], 1.5))
        - gains["c"] * de
    )
    predicted = (1 - blend) * dde_pi + blend * dde_pd
    mask = np.ones(e.size - 4, dtype=bool)
    mask[:3] = False
    assert_matches(second(e), predicted[2:-2], mask)


# --- Beyond the thesis: super-twisting and nonsingular terminal SMC (docs/derivations.md) ---
SUPER_TWISTING = {"lam": 5.0, "k1": 1.5, "k2": 2.0}


@pytest.mark.parametrize("plant", list(PLANTS))
def test_super_twisting_follows_its_law(plant):
    """s' = -k1 |s|^(1/2) sw(s) + v and v' = -k2 sw(s), v being the closed loop's integral."""
    _, sol = run(scenario(plant, "super_twisting", SUPER_TWISTING, "sat"))
    s = np.asarray(sol.s)
    v = np.asarray(sol.controller_state)[:, 0]
    g = SUPER_TWISTING
    sat = np.clip(s / 0.05, -1.0, 1.0)
    mask = np.abs(s[2:-2]) > 0.06
    assert mask.sum() > 50
    law_s = -g["k1"] * np.sqrt(np.abs(s)) * sat + v
    assert_matches(central(s), law_s[2:-2], mask)
    assert_matches(central(v), -g["k2"] * sat[2:-2], mask)


TERMINAL = {"beta": 5.0, "gamma": 1.5, "k": 3.0, "eps": 0.05}


@pytest.mark.parametrize("plant", list(PLANTS))
def test_terminal_follows_its_law(plant):
    """s = e + Phi(e')/beta obeys s' = -(k/beta) Phi'(e') sw(s) (Feng's nonsingular law),
    Phi'(x) = (x^2 + eps^2)^((gamma - 3)/2) (gamma x^2 + eps^2)."""
    _, sol = run(scenario(plant, "terminal", TERMINAL, "sat"))
    s = np.asarray(sol.s)
    g = TERMINAL
    de = central(np.asarray(sol.e))
    slope = (de**2 + g["eps"] ** 2) ** ((g["gamma"] - 3) / 2) * (
        g["gamma"] * de**2 + g["eps"] ** 2
    )
    predicted = -(g["k"] / g["beta"]) * slope * np.clip(s[2:-2] / 0.05, -1.0, 1.0)
    mask = np.abs(s[2:-2]) > 0.06
    assert mask.sum() > 50
    assert_matches(central(s), predicted, mask)


# --- Adaptive, convergence-time and integral SMC (docs/derivations.md, "Adaptive,
# convergence-time, integral and discrete SMC"), on a plant with G > 0 and one with G < 0 ---
FAMILY_PLANTS = ["van_der_pol", "inverted_pendulum"]


def sat(s):
    return np.clip(s / 0.05, -1.0, 1.0)


def on_stencil(condition):
    """Grid points of the differenced range whose whole five-point stencil meets
    ``condition`` (a rate that jumps inside the stencil cannot be differenced)."""
    c = np.asarray(condition)
    return c[:-4] & c[1:-3] & c[2:-2] & c[3:-1] & c[4:]


def away_from_kinks(s, *thresholds):
    """Grid points (of the differenced range) away from s = 0 and |s| = each threshold."""
    a = np.abs(s)
    condition = a > 0.06
    for level in thresholds:
        condition &= np.abs(a - level) > 0.02
    return on_stencil(condition)


@pytest.mark.parametrize("plant", FAMILY_PLANTS)
def test_adaptive_smc_follows_its_law(plant):
    """s' = -K sw(s), and the gain K' = kbar |s| sign(|s| - eps) above its floor mu."""
    g = {"lam": 5.0, "kbar": 2.0, "eps": 0.2, "mu": 0.5}
    _, sol = run(scenario(plant, "adaptive_smc", g, "sat"))
    s = np.asarray(sol.s)
    gain = np.asarray(sol.controller_state)[:, 0]
    assert gain[0] == g["mu"]
    mask = away_from_kinks(s, g["eps"]) & on_stencil(gain > g["mu"] + 1e-3)
    assert mask.sum() > 50
    assert_matches(central(s), (-gain * sat(s))[2:-2], mask)
    rate = g["kbar"] * np.abs(s) * np.sign(np.abs(s) - g["eps"])
    assert_matches(central(gain), rate[2:-2], mask)


@pytest.mark.parametrize("plant", FAMILY_PLANTS)
def test_adaptive_super_twisting_follows_its_law(plant):
    """s' = -alpha |s|^(1/2) sw(s) + v, v' = -2 eps alpha sw(s), alpha' = omega sign(|s| - mu)."""
    g = {"lam": 5.0, "omega": 2.0, "eps": 1.0, "mu": 0.2, "alpha_m": 1.5}
    _, sol = run(scenario(plant, "adaptive_super_twisting", g, "sat"))
    s = np.asarray(sol.s)
    v, gain = np.asarray(sol.controller_state).T
    assert gain[0] == g["alpha_m"] and v[0] == 0.0
    mask = away_from_kinks(s, g["mu"]) & on_stencil(gain > g["alpha_m"] + 1e-3)
    assert mask.sum() > 50
    assert_matches(central(s), (-gain * np.sqrt(np.abs(s)) * sat(s) + v)[2:-2], mask)
    assert_matches(central(v), (-2.0 * g["eps"] * gain * sat(s))[2:-2], mask)
    rise = g["omega"] * np.sign(np.abs(s) - g["mu"])
    assert_matches(central(gain), rise[2:-2], mask)


@pytest.mark.parametrize("plant", FAMILY_PLANTS)
def test_fixed_time_follows_its_law(plant):
    """s' = -(k1 |s|^p + k2 |s|^q) sw(s)."""
    g = {"lam": 5.0, "k1": 0.5, "k2": 0.5, "p": 0.5, "q": 1.5}
    _, sol = run(scenario(plant, "fixed_time", g, "sat"))
    s = np.asarray(sol.s)
    mask = away_from_kinks(s)
    assert mask.sum() > 50
    a = np.abs(s)
    law = -(g["k1"] * a ** g["p"] + g["k2"] * a ** g["q"]) * sat(s)
    assert_matches(central(s), law[2:-2], mask)


@pytest.mark.parametrize("plant", FAMILY_PLANTS)
def test_predefined_time_follows_its_law(plant):
    """s' = -(1/(p Tc)) exp(|s|^p) |s|^(1 - p) sw(s)."""
    g = {"lam": 5.0, "Tc": 5.0, "p": 0.5}
    _, sol = run(scenario(plant, "predefined_time", g, "sat"))
    s = np.asarray(sol.s)
    mask = away_from_kinks(s)
    assert mask.sum() > 50
    a = np.abs(s)
    law = -np.exp(a ** g["p"]) * a ** (1 - g["p"]) * sat(s) / (g["p"] * g["Tc"])
    assert_matches(central(s), law[2:-2], mask)


@pytest.mark.parametrize("plant", FAMILY_PLANTS)
def test_fast_terminal_follows_its_law(plant):
    """s = e + c |e|^rho sign(e) + Phi(e')/beta obeys s' = -(k/beta) Phi'(e') sw(s), the
    terminal law's reaching law."""
    g = {"beta": 5.0, "gamma": 1.5, "c": 1.0, "rho": 2.0, "k": 3.0, "eps": 0.05}
    _, sol = run(scenario(plant, "fast_terminal", g, "sat"))
    s = np.asarray(sol.s)
    de = central(np.asarray(sol.e))
    slope = (de**2 + g["eps"] ** 2) ** ((g["gamma"] - 3) / 2) * (
        g["gamma"] * de**2 + g["eps"] ** 2
    )
    mask = away_from_kinks(s)
    assert mask.sum() > 50
    assert_matches(central(s), -(g["k"] / g["beta"]) * slope * sat(s[2:-2]), mask)


@pytest.mark.parametrize("plant", FAMILY_PLANTS)
def test_integral_smc_stays_on_its_surface_and_follows_the_nominal_loop(plant):
    """s(0) = 0 and s' = -k sw(s) keep s at 0: e follows the nominal loop
    e'' = -Kp e - Kd e' from t = 0 (no reaching phase). s stays within rk4's error on the
    reference's stages (Van der Pol's sine: 1.2e-8 measured; 0 to rounding on a constant)."""
    g = {"Kp": 25.0, "Kd": 10.0, "k": 3.0}
    _, sol = run(scenario(plant, "integral_smc", g, "sat"))
    s = np.asarray(sol.s)
    assert s[0] == 0.0 and np.max(np.abs(s)) < 1e-7
    e = np.asarray(sol.e)
    predicted = -g["Kp"] * e[2:-2] - g["Kd"] * central(e)
    assert_matches(second(e), predicted, np.ones(e.size - 4, dtype=bool))
