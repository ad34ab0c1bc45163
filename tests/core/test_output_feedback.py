"""Output feedback in the closed loop: the sensor's readings (noise, quantiser, delay) and the
estimators that fill the states it does not measure, against the exact-state loop."""

import copy
import dataclasses
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._sim.sensor import Sensor, noise_key, noise_realisation, with_key
from smcjax._tuning.cost import make_cost

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = tomllib.loads((ROOT / "examples" / "pendulum_stabilisation.toml").read_text())
TANK = tomllib.loads((ROOT / "examples" / "conical_tank_leak.toml").read_text())


def _scenario(base=PENDULUM, t1=None, **tables):
    data = copy.deepcopy(base)
    data.update(tables)
    if t1 is not None:
        data["simulation"]["t1"] = t1
    return sj.scenario_from_dict(data)


def _simulate(scenario):
    system, params, x0, config = sj.build_closed_loop(scenario)
    return sj.simulate(system, dict(scenario.controller.gains), params, x0, config)


@pytest.fixture(scope="module")
def exact():
    return _simulate(_scenario())


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_a_noiseless_sensor_of_every_state_is_the_exact_loop(mode):
    """Reading every state without noise, quantiser or delay is today's exact feedback, to
    the last bit."""
    base = copy.deepcopy(PENDULUM)
    base["simulation"]["mode"] = mode
    plain = _simulate(_scenario(base, t1=0.5))
    read = _simulate(_scenario(base, t1=0.5, sensor={"measure": ["omega", "theta"]}))
    np.testing.assert_array_equal(np.asarray(read.u), np.asarray(plain.u))
    assert float(read.metrics["ise"]) == float(plain.metrics["ise"])


def test_the_noise_is_a_function_of_the_sample_alone():
    """Realisation k of a seed is the same in a shorter run (a rollout in pieces, a replay)
    and differs between seeds."""
    sensor = Sensor(measured=(0,), noise=(0.1,), quantisation=(0.0,), key=noise_key(3))
    long, short = noise_realisation(sensor, 100), noise_realisation(sensor, 40)
    np.testing.assert_array_equal(np.asarray(long)[:40], np.asarray(short))
    other = noise_realisation(dataclasses.replace(sensor, key=noise_key(4)), 40)
    assert not np.allclose(np.asarray(other), np.asarray(short))
    # Standard normal draws times sigma: the sample statistics of 10^4 draws.
    many = np.asarray(noise_realisation(sensor, 10_000))[:, 0]
    assert abs(many.mean()) < 0.005 and abs(many.std() - 0.1) < 0.003


@given(value=st.floats(-100, 100), q=st.floats(1e-3, 10))
@settings(max_examples=50, deadline=None)
def test_the_quantiser_rounds_to_its_step(value, q):
    sensor = Sensor(measured=(0,), noise=(0.0,), quantisation=(q,))
    reading = float(sensor.read(jnp.asarray([value]), jnp.zeros(1))[0])
    assert abs(reading - value) <= q / 2 + 1e-9 * max(1.0, abs(value))
    assert reading / q == pytest.approx(round(reading / q), abs=1e-6)


def test_a_delay_shifts_what_the_law_reads():
    """With a delay of d samples and a noiseless sensor the law acts on the state of d
    samples ago: the loop differs from the exact one, and more for a longer delay."""
    exact_loop = _simulate(_scenario(t1=1.5))
    costs = []
    for delay in (1, 5):
        sol = _simulate(_scenario(t1=1.5, sensor={"delay": delay}))
        assert not bool(sol.diverged)
        costs.append(float(sol.metrics["ise"]))
    assert float(exact_loop.metrics["ise"]) < costs[0] < costs[1]


@pytest.mark.parametrize(
    ("estimator", "ratio"),
    [
        ({"kind": "levant", "order": 2, "L": 1e4}, 3.0),
        ({"kind": "high_gain", "omega": 100.0}, 3.0),
    ],
)
def test_the_pendulum_balances_from_its_angle_alone(exact, estimator, ratio):
    """The issue's check: theta alone, noise 1e-3 rad, the estimator filling omega: upright
    (|theta| < 0.02 rad after 2 s) with an ISE within 3x of the exact-state loop's."""
    sol = _simulate(
        _scenario(sensor={"measure": ["theta"], "noise": {"theta": 1e-3}}, estimator=estimator)
    )
    ts, theta = np.asarray(sol.ts), np.asarray(sol.states)[:, 0]
    assert np.max(np.abs(theta[ts >= 2.0])) < 0.02
    assert float(sol.metrics["ise"]) < ratio * float(exact.metrics["ise"])


@pytest.mark.parametrize(("mode", "tolerance"), [("continuous", 1e-3), ("sampled", 0.1)])
def test_levant_estimates_the_rate_the_law_needs(mode, tolerance):
    """Without noise the estimator's omega converges onto the true one: to the integration's
    accuracy in continuous mode; in sampled mode to the discrete differentiator's accuracy,
    of the order of L T_s^2 (1e4 x 1e-6 = 0.01, times its constant) for the first derivative
    of an order-2 differentiator (docs/derivations.md, "Levant's differentiator")."""
    base = copy.deepcopy(PENDULUM)
    base["simulation"]["mode"] = mode
    sol = _simulate(
        _scenario(base, sensor={"measure": ["theta"]}, estimator={"kind": "levant", "L": 1e4})
    )
    ts = np.asarray(sol.ts)
    omega, estimate = np.asarray(sol.states)[:, 1], np.asarray(sol.estimator_state)[:, 1]
    late = ts > 2.0  # converged, and after the pulse's kick at 1 s
    assert np.max(np.abs(estimate[late] - omega[late])) < tolerance


def test_a_noise_batch_is_the_mean_of_its_realisations_and_particles_share_them():
    noisy = {"measure": ["theta"], "noise": {"theta": 1e-3}, "noise_seeds": 3, "seed": 5}
    scenario = _scenario(t1=0.5, sensor=noisy, estimator={"kind": "levant", "L": 1e4})
    cost = make_cost(scenario)
    own = jnp.asarray([scenario.controller.gains[n] for n in scenario.tuning.names])
    costs = np.asarray(sj.swarm_cost(scenario)(jnp.stack([own, own, 1.1 * own])))
    assert costs[0] == costs[1]  # common random numbers
    assert cost.rollouts == 3 and costs[2] != costs[0]
    one = sj.scenario_from_dict({**scenario.to_dict(), "sensor": {**noisy, "noise_seeds": 1}})
    per_realisation = []
    system, params, x0, config = sj.build_closed_loop(one)
    for i in range(3):
        sol = sj.simulate(
            with_key(system, noise_key(5, i)), dict(one.controller.gains), params, x0, config
        )
        value = sol.metrics["ise"] + 1e-6 * sol.metrics["chattering"]
        per_realisation.append(float(value))
    assert costs[0] == pytest.approx(np.mean(per_realisation), rel=1e-12)


def test_the_eso_recovers_the_tank_after_the_leak_faster_than_the_integral_alone():
    """The leak opens at 100 s: an ESO (omega_o = 20) whose disturbance estimate the law
    cancels brings the level back with a smaller error integral over the rest of the run."""

    def ise_after_leak(**tables):
        sol = _simulate(_scenario(TANK, **tables))
        ts, e = np.asarray(sol.ts), np.asarray(sol.e)
        after = ts >= 100.0
        return np.trapezoid(e[after] ** 2, ts[after])

    integral = ise_after_leak()
    eso = ise_after_leak(
        sensor={"measure": ["h"]}, estimator={"kind": "eso", "omega_o": 20.0, "compensate": True}
    )
    assert eso < 0.1 * integral


def test_another_seed_is_noise_the_tuning_cost_did_not_see():
    """``[sensor] seed = s`` simulates realisation 0 of s: the fresh noise on which
    benchmarks/bench_output_feedback.py and notebook 07 judge tuned gains differs from every
    realisation a tuning cost of seed 0 averages."""
    noisy = {"measure": ["theta"], "noise": {"theta": 1e-3}, "noise_seeds": 8}
    tuning_keys = make_cost(_scenario(t1=0.1, sensor=noisy, estimator={"kind": "levant"})).keys
    sensor = Sensor(measured=(0,), noise=(1e-3,), quantisation=(0.0,))
    seen = [
        np.asarray(noise_realisation(dataclasses.replace(sensor, key=key), 50))
        for key in tuning_keys
    ]
    for seed in (1000, 1019):
        scenario = _scenario(t1=0.1, sensor={**noisy, "seed": seed}, estimator={"kind": "levant"})
        system = sj.build_closed_loop(scenario)[0]
        np.testing.assert_array_equal(np.asarray(system.sensor.key), noise_key(seed, 0))
        fresh = np.asarray(noise_realisation(system.sensor, 50))
        assert not any(np.allclose(fresh, other) for other in seen)
