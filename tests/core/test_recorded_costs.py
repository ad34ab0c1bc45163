"""Every example scenario gives the costs and metrics recorded before the hot path was
reformulated (``recorded_costs.json``, smcjax at commit 9373f1a), to 1e-12 relative.

The reformulations (the state stepped component by component, one substep per sample without
an inner loop) change the order in which XLA evaluates the arithmetic, not the arithmetic:
the values agree to rounding. Three gain vectors per example (its own gains and two scaled
copies), at a short horizon so that the test stays fast.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._sim.simulate import rollout
from smcjax._tuning.cost import gains_from_vector

ROOT = Path(__file__).resolve().parents[2]
RECORDED = json.loads((Path(__file__).parent / "recorded_costs.json").read_text())["examples"]
RTOL = 1e-12
METRICS = ("ise", "iae", "chattering", "effort", "max_abs_u", "lyapunov_fraction")


def _scenario(example):
    record = RECORDED[example]
    scenario = sj.load_scenario(ROOT / "examples" / f"{example}.toml").replace(t1=record["t1"])
    assert list(scenario.tuning.names) == record["names"]
    return scenario, record


# The examples added after the recording (the laws beyond the thesis, a user's plant) have no
# values from before the reformulation to compare with; every earlier one is recorded.
LATER_EXAMPLES = {
    "dc_motor_position",
    "dc_motor_user_plant",
    "super_twisting_van_der_pol",
    "terminal_van_der_pol",
    "adaptive_smc_van_der_pol",
    "adaptive_super_twisting_van_der_pol",
    "fixed_time_van_der_pol",
    "predefined_time_van_der_pol",
    "fast_terminal_van_der_pol",
    "integral_smc_van_der_pol",
    "discrete_smc_van_der_pol",
    "implicit_smc_van_der_pol",
    "twisting_van_der_pol",
    "quasi_continuous_van_der_pol",
    "hosm_dc_motor_lag",
    "double_integrator_smc",
    "magnetic_levitation_smc",
    "ball_and_beam_hosm",
    "overhead_crane_hierarchical_smc",
}


def test_every_example_is_recorded():
    examples = {p.stem for p in (ROOT / "examples").glob("*.toml")}
    assert set(RECORDED) == examples - LATER_EXAMPLES


@pytest.mark.parametrize("example", sorted(RECORDED))
def test_swarm_costs_equal_the_recorded_ones(example):
    scenario, record = _scenario(example)
    costs = sj.swarm_cost(scenario)(jnp.asarray(record["vectors"]))
    np.testing.assert_allclose(np.asarray(costs), record["costs"], rtol=RTOL, atol=0)


@pytest.mark.slow
@pytest.mark.parametrize("example", sorted(RECORDED))
def test_metrics_equal_the_recorded_ones(example):
    scenario, record = _scenario(example)
    system, params, x0, config = sj.build_closed_loop(scenario)
    fixed = dict(scenario.controller.gains)

    def metrics(vector):
        gains = gains_from_vector(vector, record["names"], fixed)
        sol = rollout(system, gains, params, x0, config, save_trace=False)
        return {name: sol.metrics[name] for name in METRICS}

    got = jax.jit(jax.vmap(metrics))(jnp.asarray(record["vectors"]))
    for i, expected in enumerate(record["metrics"]):
        for name in METRICS:
            np.testing.assert_allclose(
                float(got[name][i]), expected[name], rtol=RTOL, atol=0, err_msg=name
            )
