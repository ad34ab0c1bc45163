"""The two laws beyond the thesis (docs/derivations.md, "Beyond the thesis"): super-twisting
brings s = e' + lam e and s' to zero in finite time against a Lipschitz disturbance, with a
continuous control (e then decays exponentially); nonsingular terminal SMC brings e itself to
zero in finite time. Their reaching-law identities are in test_reaching_identity.
"""

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._tuning.cost import make_cost

ROOT = Path(__file__).resolve().parents[2]
STA = ROOT / "examples" / "super_twisting_van_der_pol.toml"
TERMINAL = ROOT / "examples" / "terminal_van_der_pol.toml"


def simulate(scenario, gains=None):
    system, params, x0, config = sj.build_closed_loop(scenario)
    sol = sj.simulate(system, gains or scenario.controller.gains, params, x0, config)
    assert not bool(sol.diverged)
    return sol


def vdp(controller: dict, *, x0, t1, dt=0.01, disturbance=None, reference=None, **sim):
    return sj.scenario_from_dict(
        {
            "plant": {"name": "van_der_pol"},
            "controller": controller,
            "reference": reference or {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
            "disturbance": disturbance or {"kind": "none"},
            "simulation": {"t1": t1, "dt": dt, "x0": list(x0), **sim},
        }
    )


# --- super-twisting ------------------------------------------------------------------------
def test_super_twisting_rejects_d_10_sin_t_with_a_continuous_control():
    """|e| < 1e-3 against d = 10 sin t (|d'| <= 10 < k2), v estimates d, and u moves by a
    bounded amount per step where the sign-switching 1-SMC holding the same surface chatters:
    at most 0.18 per step from 0.3 s on, as docs/derivations.md states, after steps above 1
    in the reaching transient.
    """
    scenario = sj.load_scenario(STA)
    sol = simulate(scenario)
    ts, e, u = np.asarray(sol.ts), np.asarray(sol.e), np.asarray(sol.u)
    after = ts >= 2.0
    assert np.max(np.abs(e[after])) < 1e-3
    # On s = s' = 0, s' = -k1 |s|^(1/2) sign(s) + v - d gives v = d.
    v = np.asarray(sol.controller_state)[:, 0]
    assert np.max(np.abs(v[after] - 10.0 * np.sin(ts[after]))) < 0.3
    increments = np.abs(np.diff(u[after]))

    smc = scenario.to_dict()
    smc["controller"].update(name="smc", gains={"lam": 10.0, "k": 5.0, "eps": 20.0})
    del smc["tuning"]
    chattering = np.abs(np.diff(np.asarray(simulate(sj.scenario_from_dict(smc)).u)[after]))
    assert np.max(increments) < 1.0
    assert np.max(chattering) > 10.0
    assert np.sum(increments) < 0.05 * np.sum(chattering)
    steps = np.abs(np.diff(u))
    assert np.max(steps[ts[1:] >= 0.3]) <= 0.18
    assert np.max(steps[ts[1:] < 0.3]) > 1.0


# The gains and disturbance of the switching comparison in docs/derivations.md: L = |d'|max.
STA_GAINS = {"lam": 10.0, "k1": 8.0, "k2": 20.0}
STA_L = 10.0


def sta_tracking(switching=None):
    """Van der Pol tracking 0.1 sin t against d = 10 sin t under super-twisting, rk4 at
    dt = 1e-3 for 5 s; ``switching`` None leaves the key out (the scenario's default)."""
    controller = {"name": "super_twisting", "gains": dict(STA_GAINS), "u_limit": 200.0}
    if switching is not None:
        controller["switching"] = switching
    disturbance = {"kind": "sine", "amplitude": STA_L, "omega": 1.0}
    return vdp(controller, x0=[math.pi / 60, 0.0], t1=5.0, dt=1e-3, disturbance=disturbance)


def test_super_twisting_with_sign_is_exact_where_sat_leaves_a_layer():
    """The sign function is the super-twisting algorithm: max |e| over [3, 5] s is below 1e-6
    (the step's O(T^2) on s; measured 2.3e-7). sat with phi = 0.05 is a boundary-layer
    approximation: inside the layer w' = -k2 s / phi - d' holds s near -phi d' / k2, so |e|
    settles near phi L / (k2 lam) = 2.5e-3, an error the step does not shrink."""
    sign, sat = sta_tracking("sign"), sta_tracking("sat")
    phi = sat.controller.boundary
    assert phi == 0.05

    def late_error(scenario):
        sol = simulate(scenario)
        ts, e = np.asarray(sol.ts), np.abs(np.asarray(sol.e))
        return np.max(e[ts >= 3.0 - 1e-9])

    assert late_error(sign) < 1e-6
    layer = phi * STA_L / (STA_GAINS["k2"] * STA_GAINS["lam"])
    assert late_error(sat) == pytest.approx(layer, rel=0.05)


def test_super_twisting_defaults_to_the_sign_function():
    """Without a ``switching`` key a super-twisting scenario is the exact algorithm (sign), so
    that it gives the result pinned by the test above, not sat's boundary-layer error."""
    scenario = sta_tracking()
    assert scenario.controller.switching == "sign"
    system, _, _, _ = sj.build_closed_loop(scenario)
    assert system.controller.switching == "sign"


def test_super_twisting_sampled_updates_v_by_forward_euler():
    """In sampled mode v_(k+1) = v_k - T_s k2 sign(s_k) at every unsaturated sample."""
    scenario = sj.load_scenario(STA).replace(t1=2.0, mode="sampled", sample_time=0.01)
    sol = simulate(scenario)
    v, s, u = np.asarray(sol.controller_state)[:, 0], np.asarray(sol.s), np.asarray(sol.u)
    free = np.abs(u[:-1]) < 200.0 - 1e-9
    assert free.sum() > 150
    k2 = scenario.controller.gains["k2"]
    np.testing.assert_allclose(
        np.diff(v)[free], -0.01 * k2 * np.sign(s[:-1][free]), rtol=0, atol=1e-12
    )


def test_super_twisting_anti_windup_freezes_v_only_into_saturation():
    """v is frozen when integrating it would push u further past its limit, not otherwise."""
    scenario = vdp(
        {
            "name": "super_twisting",
            "gains": {"lam": 10.0, "k1": 10.0, "k2": 20.0},
            "switching": "sign",
            "u_limit": 5.0,
        },
        x0=[-1.0, 0.0],
        t1=1.0,
    )
    system, params, _, _ = sj.build_closed_loop(scenario)
    gains = {k: jnp.asarray(v) for k, v in scenario.controller.gains.items()}
    # s > 0 (y far below y_d): u_raw >> 5 and v' = -k2 < 0 raises u further: frozen.
    c = system.control(0.0, jnp.array([-1.0, 0.0, 0.0]), gains, params)
    assert float(c.s) > 0 and float(c.u_raw) > 5.0 and float(c.u) == 5.0
    assert float(c.controller_rate) == 0.0
    # Same s with v = 100: u_raw << -5, and v' = -k2 lowers v, raising u: integrating.
    c = system.control(0.0, jnp.array([-1.0, 0.0, 100.0]), gains, params)
    assert float(c.s) > 0 and float(c.u_raw) < -5.0 and float(c.u) == -5.0
    assert float(c.controller_rate) == -20.0


# --- nonsingular terminal SMC ----------------------------------------------------------------
def test_terminal_reaches_zero_in_finite_time():
    """Started on s = 0 (eps = 0), e follows e' = -(beta |e|)^(1/gamma) sign(e) and over this
    1.5 s run is a numerical zero from T = gamma/(gamma - 1) |e0|^(1 - 1/gamma) / beta^(1/gamma)
    on, as derived (later, rk4's error on the non-Lipschitz law lets it creep up:
    docs/derivations.md); the linear surface with the same initial e'/e only decays
    exponentially."""
    beta, gamma, e0 = 2.0, 1.5, -0.2
    de0 = (beta * abs(e0)) ** (1 / gamma)
    T = gamma / (gamma - 1) * abs(e0) ** (1 - 1 / gamma) / beta ** (1 / gamma)
    on_surface = dict(x0=[-e0, -de0], t1=1.5, dt=1e-3, reference={"kind": "constant"})
    gains = {"beta": beta, "gamma": gamma, "k": 5.0, "eps": 0.0}
    sol = simulate(vdp({"name": "terminal", "gains": gains}, **on_surface))
    ts, e = np.asarray(sol.ts), np.abs(np.asarray(sol.e))
    before = ts <= 0.9 * T
    closed_form = abs(e0) * (1 - ts[before] / T) ** (gamma / (gamma - 1))
    np.testing.assert_allclose(e[before], closed_form, rtol=2e-2)
    assert e[ts <= 0.99 * T].min() > 1e-7  # not before T
    assert e[ts >= 1.01 * T].max() < 1e-7  # numerical zero from T on

    lam = de0 / abs(e0)
    linear = simulate(
        vdp({"name": "smc", "gains": {"lam": lam, "k": 5.0, "eps": 0.0}}, **on_surface)
    )
    e_linear = np.abs(np.asarray(linear.e))
    at = np.searchsorted(ts, 1.2 * T)
    np.testing.assert_allclose(e_linear[at], abs(e0) * math.exp(-lam * ts[at]), rtol=1e-2)
    assert e_linear[at] > 1e-3


# --- gains ---------------------------------------------------------------------------------
TERMINAL_GAINS = {"beta": 5.0, "gamma": 1.5, "k": 20.0, "eps": 0.01}


@settings(max_examples=30, deadline=None)
@given(
    st.one_of(
        st.floats(min_value=0.0, max_value=1.0),
        st.floats(min_value=2.0, allow_nan=False, allow_infinity=False),
    )
)
def test_terminal_refuses_gamma_outside_1_2(gamma):
    with pytest.raises(sj.ConfigError, match=r"^gain gamma of terminal must be in \(1, 2\)"):
        vdp({"name": "terminal", "gains": {**TERMINAL_GAINS, "gamma": gamma}}, x0=[0, 0], t1=1)


@settings(max_examples=30, deadline=None)
@given(st.floats(min_value=1.0, max_value=2.0, exclude_min=True, exclude_max=True))
def test_terminal_accepts_gamma_inside_1_2(gamma):
    sc = vdp({"name": "terminal", "gains": {**TERMINAL_GAINS, "gamma": gamma}}, x0=[0, 0], t1=1)
    assert sc.controller.gains["gamma"] == gamma


@pytest.mark.parametrize("bounds", [[1.0, 1.5], [1.2, 2.0], [0.5, 3.0]])
def test_terminal_tuning_bounds_stay_inside_1_2(bounds):
    data = sj.load_scenario(TERMINAL).to_dict()
    data["tuning"] = {"bounds": {"gamma": bounds}}
    with pytest.raises(sj.ConfigError, match=r"gamma of terminal must be in \(1, 2\)"):
        sj.scenario_from_dict(data)


@pytest.mark.parametrize("controller", ["super_twisting", "terminal"])
def test_relative_degree_2_only(controller):
    gains = TERMINAL_GAINS if controller == "terminal" else {"lam": 1.0, "k1": 1.0, "k2": 1.0}
    with pytest.raises(sj.ConfigError, match="relative degree 2"):
        sj.scenario_from_dict(
            {
                "plant": {"name": "conical_tank"},
                "controller": {"name": controller, "gains": gains},
                "reference": {"kind": "constant", "value": 3.0},
                "simulation": {"t1": 1.0, "dt": 0.01, "x0": [2.0]},
            }
        )


# --- transformations and tuning --------------------------------------------------------------
@pytest.mark.parametrize("path", [STA, TERMINAL], ids=["super_twisting", "terminal"])
def test_reverse_and_forward_gradients_agree(path):
    """jax.grad through the whole rollout is finite, non-zero and equals forward mode."""
    scenario = sj.load_scenario(path).replace(t1=1.0)
    cost = make_cost(scenario)
    vector = jnp.array([scenario.controller.gains[n] for n in scenario.tuning.names])
    reverse = jax.jit(jax.grad(cost))(vector)
    forward = jax.jit(jax.jacfwd(cost))(vector)
    assert np.all(np.isfinite(reverse)) and np.any(reverse != 0)
    np.testing.assert_allclose(reverse, forward, rtol=1e-6, atol=1e-14)


@pytest.mark.slow
@pytest.mark.parametrize("path", [STA, TERMINAL], ids=["super_twisting", "terminal"])
def test_tune_and_refine(path):
    """A small MPSO run (the swarm vmapped) stays inside the [tuning] box, and the swarm's
    cost of its best gains is what a single rollout of them costs; refine takes finite
    gradient steps and never returns worse gains."""
    scenario = sj.load_scenario(path).replace(t1=2.0)
    tuned = sj.tune(scenario, particles=6, subswarms=2, iterations=3, seed=1)
    for name, (lo, hi) in scenario.tuning.bounds.items():
        assert lo <= tuned.gains[name] <= hi
    assert np.isfinite(tuned.cost)
    assert tuned.swarm_cost == pytest.approx(tuned.cost, rel=1e-9)
    refined = sj.refine(scenario.replace(gains=tuned.gains), steps=2)
    assert np.isfinite(refined.grad_norm)
    assert refined.final_cost <= refined.start_cost
