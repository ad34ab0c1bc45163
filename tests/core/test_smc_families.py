"""The sliding-mode families beyond the thesis (docs/derivations.md, "Adaptive,
convergence-time, integral and discrete SMC"): adaptive gains that rise and fall, reaching
times bounded whatever the initial state, integral SMC without a reaching phase, Gao's
discrete-time law and the implicit discretisation of the switching term. Their reaching-law
identities are in test_reaching_identity; their gain rules in tests/schema/test_discretisation.
"""

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import smcjax as sj
from smcjax._tuning.cost import make_cost

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def example(name: str):
    return sj.load_scenario(EXAMPLES / f"{name}_van_der_pol.toml")


def simulate(scenario, x0=None):
    system, params, default_x0, config = sj.build_closed_loop(scenario)
    sol = sj.simulate(
        system, scenario.controller.gains, params, default_x0 if x0 is None else x0, config
    )
    assert not bool(sol.diverged)
    return sol


def arrays(sol):
    return (np.asarray(sol.ts), np.asarray(sol.e), np.asarray(sol.u), np.asarray(sol.s))


def changed(scenario, **controller):
    """The scenario with these [controller] keys replaced (no [tuning], whose box may not fit
    the new law)."""
    data = scenario.to_dict()
    data["controller"].update(controller)
    data.pop("tuning", None)
    return sj.scenario_from_dict(data)


# --- adaptive gains ------------------------------------------------------------------------
def test_adaptive_smc_gain_rises_in_the_pulse_and_falls_after_it():
    """Against the pulse d = 10 over [2, 4) s the gain rises during the pulse and falls below
    half its peak within 5 s of its end; once |s| has been inside eps it stays within
    Plestan's bound (eps^2 + D^2/kbar)^(1/2) (docs/derivations.md)."""
    scenario = example("adaptive_smc")
    g = scenario.controller.gains
    pulse = scenario.disturbance.fields
    start, end = pulse["start"], pulse["start"] + pulse["width"]
    height = pulse["area"] / pulse["width"]
    sol = simulate(scenario)
    ts, _, _, s = arrays(sol)
    gain = np.asarray(sol.controller_state)[:, 0]
    assert gain[0] == g["mu"]
    before = gain[np.searchsorted(ts, start) - 1]
    during = (ts >= start) & (ts < end)
    peak = gain[during].max()
    assert peak > 2.0 * before and peak > height  # it rose to hold the pulse
    after = (ts >= end) & (ts <= end + 5.0)
    assert gain[after].min() < 0.5 * peak  # and fell back
    assert gain[-1] < 0.1 * peak
    inside = np.flatnonzero(np.abs(s) <= g["eps"])[0]
    bound = math.sqrt(g["eps"] ** 2 + height**2 / g["kbar"])
    assert np.max(np.abs(s[inside:])) <= bound


def test_adaptive_super_twisting_gain_rises_at_the_jumps_and_falls_between():
    """The pulse's two jumps push s out of |s| <= mu: the gain rises after each, falls back to
    its floor on the sliding mode in between (v then holds the constant d), and is at the floor
    at the end."""
    scenario = example("adaptive_super_twisting")
    g = scenario.controller.gains
    pulse = scenario.disturbance.fields
    start, end = pulse["start"], pulse["start"] + pulse["width"]
    sol = simulate(scenario)
    ts = np.asarray(sol.ts)
    v, gain = np.asarray(sol.controller_state).T
    floor = g["alpha_m"]
    assert gain[0] == floor
    for jump in (start, end):
        window = (ts >= jump) & (ts < jump + 1.0)
        assert gain[window].max() > 5.0 * floor
        assert gain[np.searchsorted(ts, jump + 1.5)] < 1.1 * floor
    assert gain[-1] < 1.1 * floor
    holding = (ts > start + 1.5) & (ts < end)
    assert np.max(np.abs(v[holding] - pulse["area"] / pulse["width"])) < 0.1


# --- convergence-time laws -----------------------------------------------------------------
def double_integrator(controller: dict, t1: float, **simulation):
    return sj.scenario_from_dict(
        {
            "plant": {"name": "double_integrator"},
            "controller": controller,
            "simulation": {"t1": t1, "dt": 1e-3, "x0": [1.0, 0.0], **simulation},
        }
    )


def reaching_times(scenario, errors):
    """The reaching_time metric from e(0) = each error, e'(0) = 0 (one compiled rollout)."""
    system, params, _, config = sj.build_closed_loop(scenario)
    gains = scenario.controller.gains
    out = {}
    for e0 in errors:
        sol = sj.simulate(system, gains, params, jnp.array([-e0, 0.0]), config, save_trace=False)
        assert not bool(sol.diverged)
        out[e0] = float(sol.metrics["reaching_time"])
    return out


FIXED_TIME = {"lam": 2.0, "k1": 5.0, "k2": 5.0, "p": 0.5, "q": 1.5}
DECADES = (1e-2, 1e-1, 1.0, 10.0, 100.0)


def test_fixed_time_reaching_time_is_bounded_over_four_decades():
    """From e(0) = 1e-2 to 1e2 (s(0) = lam e(0)) every reaching time is below
    1/(k1 (1 - p)) + 1/(k2 (q - 1)) = 0.8 s, and the one from 1e2 is at most 2.5x the one
    from 1 (1.6x: the closed form 2/5 (atan(s0^(1/2)) - atan(phi^(1/2))) gives 0.587 and
    0.369 s); the power-rate term alone (k2 -> 0) takes 10x, as sqrt(100)."""
    g = FIXED_TIME
    bound = 1 / (g["k1"] * (1 - g["p"])) + 1 / (g["k2"] * (g["q"] - 1))
    controller = {"name": "fixed_time", "gains": g, "switching": "sign", "boundary": 1e-3}
    times = reaching_times(double_integrator(controller, 1.0), DECADES)
    assert all(0.0 < t < bound for t in times.values())
    assert times[100.0] <= 2.5 * times[1.0]
    phi = 1e-3
    for e0 in (1.0, 100.0):
        closed = 0.4 * (math.atan(math.sqrt(g["lam"] * e0)) - math.atan(math.sqrt(phi)))
        assert times[e0] == pytest.approx(closed, abs=2e-3)

    power_rate = {**controller, "gains": {**g, "k2": 1e-9}}
    slow = reaching_times(double_integrator(power_rate, 8.0), (1.0, 100.0))
    assert slow[100.0] / slow[1.0] == pytest.approx(10.0, rel=0.05)


def test_predefined_time_reaching_time_is_below_its_gain():
    """The reaching time is Tc (exp(-phi^p) - exp(-|s(0)|^p)) to the band phi, below Tc
    whatever s(0)."""
    g = {"lam": 2.0, "Tc": 0.5, "p": 0.5}
    controller = {"name": "predefined_time", "gains": g, "boundary": 1e-3}
    times = reaching_times(double_integrator(controller, 1.0), (1e-2, 1.0, 2.0))
    for e0, t in times.items():
        closed = g["Tc"] * (math.exp(-(1e-3 ** g["p"])) - math.exp(-((g["lam"] * e0) ** g["p"])))
        assert t < g["Tc"]
        assert t == pytest.approx(closed, abs=2e-3)


def test_fast_terminal_reaches_zero_at_its_closed_form_time_before_terminal():
    """Started on s = 0 (eps = 0), e' = -(beta (|e| + c |e|^rho))^(1/gamma) sign(e): e is
    a numerical zero from T = int_0^|e0| de / (beta (e + c e^rho))^(1/gamma) on, sooner than
    the terminal surface's gamma/(gamma - 1) |e0|^(1 - 1/gamma) / beta^(1/gamma)."""
    beta, gamma, c, rho, e0 = 2.0, 1.5, 1.0, 2.0, -5.0
    de0 = (beta * (abs(e0) + c * abs(e0) ** rho)) ** (1 / gamma)
    T = quad(lambda x: (beta * (x + c * x**rho)) ** (-1 / gamma), 0.0, abs(e0))[0]
    T_terminal = gamma / (gamma - 1) * abs(e0) ** (1 - 1 / gamma) / beta ** (1 / gamma)
    assert T < 0.75 * T_terminal  # 2.27 s against 3.23 s
    gains = {"beta": beta, "gamma": gamma, "c": c, "rho": rho, "k": 5.0, "eps": 0.0}
    scenario = sj.scenario_from_dict(
        {
            "plant": {"name": "van_der_pol"},
            "controller": {"name": "fast_terminal", "gains": gains},
            "simulation": {"t1": 3.0, "dt": 1e-3, "x0": [-e0, -de0]},
        }
    )
    sol = simulate(scenario)
    ts, e = np.asarray(sol.ts), np.abs(np.asarray(sol.e))
    assert e[ts <= 0.98 * T].min() > 1e-6
    assert e[(ts >= 1.02 * T) & (ts <= 1.2 * T)].max() < 1e-6


# --- integral SMC --------------------------------------------------------------------------
def test_integral_smc_has_no_reaching_phase():
    """On the exact model s(0) = 0 and |s| < 1e-6 from t = 0, from x1 = 0.5 where 1-SMC's
    s = e' + lam e starts at lam e(0); against d = 10 sin t (the example) |s| stays in the
    boundary layer from t = 0 and e follows the nominal loop e'' = -Kp e - Kd e'."""
    scenario = example("integral_smc")
    data = scenario.to_dict()
    data["disturbance"] = {"kind": "none"}
    data.pop("tuning")
    quiet = sj.scenario_from_dict(data)
    sol = simulate(quiet)
    s = np.asarray(sol.s)
    assert s[0] == 0.0 and np.max(np.abs(s)) < 1e-6
    assert float(sol.metrics["reaching_time"]) == 0.0

    g = scenario.controller.gains
    sol = simulate(scenario)
    ts, e, _, s = arrays(sol)
    phi, amplitude = scenario.controller.boundary, scenario.disturbance.fields["amplitude"]
    assert np.max(np.abs(s)) <= phi * amplitude / g["k"] + 1e-9
    # The nominal loop from the same start: poles -5, -5 (Kp = 25, Kd = 10).
    assert g["Kp"] == 25.0 and g["Kd"] == 10.0
    e0, de0 = e[0], 0.1 - 0.0
    nominal = (e0 + (de0 + 5.0 * e0) * ts) * np.exp(-5.0 * ts)
    assert np.max(np.abs(e - nominal)) < 2e-3


def test_integral_smc_starts_from_what_a_noiseless_sensor_reads():
    """The law's w(0) is e'(0) as the law sees it: through a noiseless sensor of every state
    the loop is the exact one to the last bit."""
    data = example("integral_smc").replace(t1=0.2).to_dict()
    data.pop("tuning")
    plain = simulate(sj.scenario_from_dict(data))
    data["sensor"] = {"measure": ["x2", "x1"]}
    read = simulate(sj.scenario_from_dict(data))
    np.testing.assert_array_equal(np.asarray(read.u), np.asarray(plain.u))
    np.testing.assert_array_equal(np.asarray(read.controller_state), plain.controller_state)


# --- discrete-time SMC and the implicit switching term ------------------------------------
GAO = {"lam": 2.0, "q": 4.0, "eps": 1.0}
SAMPLE = 0.05


def gao_on_double_integrator(discretisation: str):
    controller = {"name": "discrete_smc", "gains": GAO, "discretisation": discretisation}
    scenario = double_integrator(controller, 3.0, mode="sampled", sample_time=SAMPLE)
    return np.asarray(simulate(scenario).s)[:: round(SAMPLE / 1e-3)]


def test_discrete_smc_follows_gaos_law_exactly_on_a_double_integrator():
    """s_(k+1) = (1 - q T) s_k - eps T sign(s_k) at the samples to rounding (the ZOH is exact
    on a double integrator), and from the first sample inside it |s_k| < eps T."""
    s = gao_on_double_integrator("explicit")
    T, g = SAMPLE, GAO
    predicted = (1 - g["q"] * T) * s[:-1] - g["eps"] * T * np.sign(s[:-1])
    np.testing.assert_allclose(s[1:], predicted, rtol=0, atol=1e-13)
    inside = np.flatnonzero(np.abs(s) < g["eps"] * T)[0]
    assert inside < s.size // 2 and np.all(np.abs(s[inside:]) < g["eps"] * T)


def test_implicit_gao_lands_s_on_zero():
    """Implicit Euler of the set-valued sign: sigma_k = sat((1 - q T) s_k / (eps T)) brings s
    to 0 at the first sample it can and keeps it there, where the explicit law alternates
    around it."""
    s = gao_on_double_integrator("implicit")
    zero = np.flatnonzero(np.abs(s) < 1e-12)
    assert zero.size and np.max(np.abs(s[zero[0] :])) < 1e-12
    explicit = gao_on_double_integrator("explicit")
    assert np.min(np.abs(explicit[zero[0] :])) > 1e-3


def test_implicit_discretisation_removes_the_sample_rate_chattering():
    """1-SMC sampled at 0.05 s, the same gains: the implicit switching term's u has at least
    10 times less total variation in steady state (t >= 5 s) than the explicit one's, and no
    larger |e| (the example: 136 times less, max |e| 0.045 vs 0.080 measured)."""
    implicit = example("implicit_smc")
    assert implicit.simulation.sample_time == 0.05
    explicit = changed(implicit, discretisation="explicit")
    results = {}
    for name, scenario in (("implicit", implicit), ("explicit", explicit)):
        ts, e, u, _ = arrays(simulate(scenario))
        steady = ts >= 5.0
        results[name] = (np.sum(np.abs(np.diff(u[steady]))), np.max(np.abs(e[steady])))
    assert results["explicit"][0] >= 10.0 * results["implicit"][0]
    assert results["implicit"][1] <= results["explicit"][1]


def test_explicit_is_todays_law_and_not_written():
    """``discretisation = "explicit"`` is the default: the same program and costs bit for bit
    as leaving it out, and the resolved document does not write it (documents from before the
    setting read the same)."""
    scenario = sj.load_scenario(EXAMPLES / "van_der_pol_tracking.toml").replace(t1=0.5)
    named = changed(scenario, discretisation="explicit")
    assert "discretisation" not in scenario.to_dict()["controller"]
    assert "discretisation" not in named.to_dict()["controller"]
    vector = jnp.asarray([[scenario.controller.gains[k] for k in scenario.tuning.names]])
    data = named.to_dict()
    data["tuning"] = scenario.to_dict()["tuning"]
    named = sj.scenario_from_dict(data)
    assert np.asarray(sj.swarm_cost(named)(vector)) == np.asarray(sj.swarm_cost(scenario)(vector))


# --- transformations and tuning --------------------------------------------------------------
FAMILIES = (
    "adaptive_smc",
    "adaptive_super_twisting",
    "fixed_time",
    "predefined_time",
    "fast_terminal",
    "integral_smc",
    "discrete_smc",
    "implicit_smc",
)


@pytest.mark.parametrize("name", ["fixed_time", "integral_smc", "discrete_smc"])
def test_reverse_and_forward_gradients_agree(name):
    """jax.grad through the whole rollout is finite, non-zero and equals forward mode."""
    scenario = example(name).replace(t1=0.5)
    cost = make_cost(scenario)
    vector = jnp.array([scenario.controller.gains[n] for n in scenario.tuning.names])
    reverse = jax.jit(jax.grad(cost))(vector)
    forward = jax.jit(jax.jacfwd(cost))(vector)
    assert np.all(np.isfinite(reverse)) and np.any(reverse != 0)
    np.testing.assert_allclose(reverse, forward, rtol=1e-6, atol=1e-14)


@pytest.mark.slow
@pytest.mark.parametrize("name", FAMILIES)
def test_tune_and_refine(name):
    """A small MPSO run stays inside the [tuning] box, the swarm's cost of its best gains is
    a single rollout's, and refine takes finite gradient steps and never returns worse
    gains."""
    scenario = example(name).replace(t1=1.0)
    tuned = sj.tune(scenario, particles=4, subswarms=2, iterations=2, seed=1)
    for gain, (lo, hi) in scenario.tuning.bounds.items():
        assert lo <= tuned.gains[gain] <= hi
    assert np.isfinite(tuned.cost)
    assert tuned.swarm_cost == pytest.approx(tuned.cost, rel=1e-9)
    refined = sj.refine(scenario.replace(gains=tuned.gains), steps=2)
    assert np.isfinite(refined.grad_norm)
    assert refined.final_cost <= refined.start_cost


def test_the_trace_reports_the_adaptive_gain(cli, tmp_path):
    """The gain is the law's state: the trace's ``adaptive_gain`` column (beside
    super-twisting's ``v``), starting at its floor."""
    import csv

    import tomli_w

    data = example("adaptive_super_twisting").to_dict()
    data["simulation"].update(t1=0.05, sample_time=0.05)  # None is no TOML value
    path = tmp_path / "asta.toml"
    path.write_text(tomli_w.dumps(data))
    run = cli("simulate", path, "--out", tmp_path / "trace.csv")
    assert run.returncode == 0, run.stderr
    with open(tmp_path / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {"v", "adaptive_gain"} <= set(rows[0])
    assert float(rows[0]["adaptive_gain"]) == data["controller"]["gains"]["alpha_m"]
