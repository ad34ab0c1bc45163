"""The ``[robust]`` table, its scenario grid and aggregates, and robust tuning.

The decisive test tunes the inverted pendulum's PID-SMC twice with the same small swarm and
seed, once on the nominal plant and once on the worst case of its +-10 % pendulum-mass
corners (the controller's model keeps the nominal mass), and checks that the robust gains
have the lower worst-case cost over that grid.
"""

import copy
import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._tuning.cost import make_cost
from smcjax._tuning.robust import (
    aggregate_costs,
    grid_costs,
    robust_cost,
    robust_grid,
)
from smcjax._tuning.tune import tune

# The 1-SMC on Van der Pol: a model-based law (so a parameter mismatch shows) that compiles fast.
VDP = {
    "plant": {"name": "van_der_pol"},
    "controller": {"name": "smc", "gains": {"lam": 5.0, "k": 5.0, "eps": 1.0}, "u_limit": 200.0},
    "reference": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
    "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    "simulation": {"t1": 0.3, "dt": 0.01, "x0": [0.05, 0.0]},
    "tuning": {"bounds": {"lam": [0.5, 50.0], "k": [0.5, 50.0]}},
}
# Chapter 3's pendulum stabilisation (examples/pendulum_stabilisation.toml) on a 1 s horizon
# with a 10 ms step, the pulse at 0.2 s.
PENDULUM = {
    "plant": {"name": "inverted_pendulum"},
    "controller": {
        "name": "pid_smc",
        "gains": {"Kp": 105.0, "Ki": 4.0, "Kd": 0.8, "k": 35.0, "ksc": 1.5},
        "u_limit": 20.0,
    },
    "reference": {"kind": "constant", "value": 0.0},
    "disturbance": {"kind": "pulse", "area": 1.0, "start": 0.2, "width": 0.01},
    "simulation": {"t1": 1.0, "dt": 0.01, "x0": [0.05235987755982988, 0.0]},
    "tuning": {
        "bounds": {
            "Kp": [1.0, 1000.0],
            "Ki": [0.1, 1000.0],
            "Kd": [0.05, 10.0],
            "k": [1.0, 500.0],
            "ksc": [0.01, 100.0],
        },
        "log_scale": True,
    },
    "robust": {"vary": {"m": 0.1}, "aggregate": "worst"},
}
# Same swarm for both runs (particles, subswarms, iterations, seed, chunk); the robust CLI
# test runs the same tuning.
PENDULUM_SWARM = dict(particles=12, subswarms=3, iterations=10, seed=0, checkpoint_every=10)


def _with_robust(robust, base=VDP):
    data = copy.deepcopy(base)
    data["robust"] = robust
    return data


@pytest.mark.parametrize(
    ("robust", "message"),
    [
        ({"vary": {"mu": 0.1}, "spread": 1}, "unknown key 'spread' in [robust]; valid: vary,"),
        ({"vary": {"m": 0.1}}, "unknown van_der_pol parameter 'm' in [robust] vary; valid: a, mu"),
        ({"vary": {"mu": 0.1}, "aggregate": "max"}, "unknown robust aggregate 'max'; valid: mean"),
        ({"vary": {"mu": 0.1}, "method": "grid"}, "unknown robust method 'grid'; valid: corners"),
        ({"vary": {"mu": 1.5}}, "robust.vary.mu must be a fraction in (0, 1)"),
        ({"vary": {"mu": "ten"}}, "robust.vary.mu must be a number"),
        ({"vary": {"mu": 0.1}, "method": "lhs"}, "robust method 'lhs' needs samples = N"),
        ({"vary": {"mu": 0.1}, "samples": 0}, "robust.samples must be a whole number >= 1"),
        ({"vary": {"mu": 0.1}, "seed": 3}, "robust.seed is a setting of method 'lhs' only"),
        ({"vary": {"mu": 0.1}, "cvar_level": 0.5}, "cvar_level is a setting of aggregate 'cvar'"),
        (
            {"vary": {"mu": 0.1}, "aggregate": "cvar", "cvar_level": 1.0},
            "robust.cvar_level must be in (0, 1)",
        ),
        ({"aggregate": "mean"}, "[robust] needs parameters to vary"),
        ({"disturbances": []}, "disturbances must be a non-empty list of tables"),
        ({"disturbances": [{"kind": "wind"}]}, "unknown robust.disturbances[0] kind 'wind'"),
        ({"disturbances": [{"kind": "sine", "phase": 1.0}]}, "unknown key 'phase'"),
        (
            {"disturbances": [{"kind": "pulse", "width": 0.001}]},
            "pulse width 0.001 s is shorter than dt",
        ),
    ],
)
def test_bad_robust_tables_are_one_line_errors(robust, message):
    with pytest.raises(sj.ConfigError, match=re.escape(message)) as info:
        sj.scenario_from_dict(_with_robust(robust))
    assert "\n" not in str(info.value)


def test_a_parameter_whose_nominal_value_is_zero_cannot_vary():
    with pytest.raises(sj.ConfigError, match="the nominal b is 0"):
        sj.scenario_from_dict(_with_robust({"vary": {"b": 0.1}}, base=PENDULUM))


def test_the_resolved_table_round_trips_through_gains_json():
    robust = {
        "vary": {"mu": 0.2, "a": 0.1},
        "samples": 5,
        "seed": 7,
        "disturbances": [{"kind": "none"}, {"kind": "sine", "amplitude": 5.0}],
        "aggregate": "cvar",
    }
    scenario = sj.scenario_from_dict(_with_robust(robust))
    assert scenario.robust == {
        "vary": {"mu": 0.2, "a": 0.1},
        "method": "lhs",
        "samples": 5,
        "seed": 7,
        "disturbances": [{"kind": "none"}, {"kind": "sine", "amplitude": 5.0, "omega": 1.0}],
        "aggregate": "cvar",
        "cvar_level": 0.9,
    }
    again = sj.scenario_from_dict(json.loads(json.dumps(scenario.to_dict())))
    assert again.robust == scenario.robust
    assert scenario.replace(gains={"lam": 50.0}).robust == scenario.robust


def test_corner_and_latin_hypercube_grids():
    corners = robust_grid(sj.scenario_from_dict(_with_robust({"vary": {"mu": 0.1, "a": 0.2}})))
    assert [tuple(f.values()) for f in corners.factors] == [
        (0.9, 0.8),
        (0.9, 1.2),
        (1.1, 0.8),
        (1.1, 1.2),
    ]
    np.testing.assert_allclose(corners.params.mu, 3.0 * np.array([0.9, 0.9, 1.1, 1.1]))
    np.testing.assert_allclose(corners.params.b, 1.0)  # not varied
    assert corners.shape == (1, 4)  # the scenario's own disturbance

    def lhs(seed):
        table = {"vary": {"mu": 0.1, "a": 0.2}, "samples": 8, "seed": seed}
        return robust_grid(sj.scenario_from_dict(_with_robust(table)))

    grid = lhs(1)
    for name, fraction in (("mu", 0.1), ("a", 0.2)):
        unit = (np.array([f[name] for f in grid.factors]) - (1 - fraction)) / (2 * fraction)
        assert sorted(np.floor(unit * 8).astype(int)) == list(range(8)), name
    assert lhs(1).factors == grid.factors and lhs(2).factors != grid.factors


def test_aggregates():
    costs = jnp.asarray([[1.0, 5.0, 2.0, 4.0], [3.0, 8.0, 6.0, 7.0]])
    assert float(aggregate_costs(costs, "mean")) == 4.5
    assert float(aggregate_costs(costs, "worst")) == 8.0
    # The worst 25 % of 8 scenarios: the two largest; 0.8 of one scenario: the worst one.
    assert float(aggregate_costs(costs, "cvar", 0.75)) == 7.5
    assert float(aggregate_costs(costs, "cvar", 0.9)) == 8.0
    # The worst 30 %: 8, 7 and 0.4 of 6.
    assert float(aggregate_costs(costs, "cvar", 0.7)) == pytest.approx((8 + 7 + 0.4 * 6) / 2.4)
    diverged = costs.at[0, 0].set(jnp.inf)
    for how in ("mean", "worst", "cvar"):
        assert float(aggregate_costs(diverged, how, 0.9)) == np.inf


def test_grid_costs_are_the_scenarios_costs_under_a_nominal_model():
    """Each grid entry is the cost of its disturbance variant; varied parameters reach the
    plant only, not the controller's model."""
    disturbances = [
        {"kind": "sine", "amplitude": 5.0, "omega": 2.0},
        {"kind": "none"},
        {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    ]
    varied = sj.scenario_from_dict(
        _with_robust({"vary": {"b": 0.1}, "disturbances": disturbances})
    )
    unvaried = sj.scenario_from_dict(_with_robust({"disturbances": disturbances}))
    vector = jnp.asarray([5.0, 5.0])
    costs = np.asarray(jax.jit(grid_costs(varied))(vector))
    nominal = np.asarray(jax.jit(grid_costs(unvaried))(vector))
    assert costs.shape == robust_grid(varied).shape == (3, 2) and nominal.shape == (3, 1)
    assert float(aggregate_costs(costs)) == costs.max()
    # The same plants under a controller that knows b, and the nominal plant, in one vmap.
    grid_params = robust_grid(varied).params
    params = jax.tree.map(
        lambda leaf, value: jnp.append(leaf, value), grid_params, varied.plant.parameters()
    )
    for i, disturbance in enumerate(disturbances):
        known = make_cost(sj.scenario_from_dict({**VDP, "disturbance": disturbance}))
        reference = np.asarray(jax.jit(jax.vmap(known, in_axes=(None, 0)))(vector, params))
        # The same b with and without the controller's knowing it: different costs.
        assert np.all(np.abs(reference[:2] / costs[i] - 1.0) > 1e-4), disturbance
        assert reference[2] == pytest.approx(nominal[i, 0], rel=1e-13), disturbance


def test_robust_tuning_lowers_the_worst_case_of_a_mass_variation():
    scenario = sj.scenario_from_dict(PENDULUM)
    nominal = tune(scenario, **PENDULUM_SWARM)
    robust = tune(scenario, cost_fn=robust_cost(scenario), **PENDULUM_SWARM)
    names = scenario.tuning.names
    vectors = jnp.asarray([[r.gains[n] for n in names] for r in (nominal, robust)])
    costs = np.asarray(jax.jit(jax.vmap(grid_costs(scenario)))(vectors))  # (2, 1, 2)
    worst_nominal, worst_robust = costs.max(axis=(1, 2))
    assert robust.cost == pytest.approx(worst_robust, rel=1e-12)
    assert worst_robust < worst_nominal
    # The mismatch matters: the two masses cost the nominally tuned gains differently.
    assert abs(costs[0, 0, 0] - costs[0, 0, 1]) > 0.01 * worst_nominal
