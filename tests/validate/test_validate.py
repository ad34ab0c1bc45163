"""Monte Carlo validation (``smcjax.validate``): the draws (held out, reproducible, of the
distribution asked for), each sample's cost equal to its own rollout's, the batching, the
constraints' fractions and divergent samples counted as data."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._sim.build import build_closed_loop
from smcjax._spec.schema import scenario_from_dict
from smcjax._tuning.cost import objective_value
from smcjax._tuning.validate import (
    REPORTED_METRICS,
    Marginal,
    factors_from_unit,
    marginals,
    percentiles,
    unit_draws,
)


def test_draws_have_the_distribution_asked_for():
    laws = {"m": Marginal("normal", 0.05), "l": Marginal("uniform", 0.1)}
    factors = factors_from_unit(unit_draws(200_000, 2, seed=3), laws)
    n = len(factors)
    # Mean and std of the normal factor within 5 standard errors.
    assert abs(factors[:, 0].mean() - 1.0) < 5 * 0.05 / np.sqrt(n)
    assert abs(factors[:, 0].std() - 0.05) < 5 * 0.05 / np.sqrt(2 * n)
    assert np.all(np.abs(factors[:, 1] - 1.0) <= 0.1)
    assert abs(factors[:, 1].std() - 0.1 / np.sqrt(3)) < 5 * 0.1 / np.sqrt(n)
    assert np.all(np.isfinite(factors))


def test_draws_are_held_out_from_the_tuning_seeds():
    # The Latin-hypercube grid and the swarm draw from default_rng(seed): the validation
    # stream of any seed starts elsewhere.
    for seed in range(20):
        ours = unit_draws(4, 1, seed)[:, 0]
        for other in range(20):
            theirs = np.random.default_rng(other).random(4)
            assert not np.any(np.isin(ours, theirs))
            assert not np.any(np.isin(ours, 1.0 - theirs))
    assert np.array_equal(unit_draws(5, 2, 7), unit_draws(5, 2, 7))


def test_a_box_without_a_distribution_is_sampled_uniformly(vdp):
    vdp["robust"] = {"vary": {"mu": 0.1}}
    assert marginals(scenario_from_dict(vdp)) == {"mu": Marginal("uniform", 0.1)}
    # Neither: every parameter of the plant within +-10 % (the thesis's variations).
    vdp["robust"] = {"disturbances": [{"kind": "none"}]}
    expected = {name: Marginal("uniform", 0.1) for name in ("a", "mu", "b")}
    assert marginals(scenario_from_dict(vdp)) == expected
    result = sj.validate(scenario_from_dict(vdp), samples=2)
    assert set(result.parameters) == set(expected)


def test_each_sample_is_its_own_rollout_and_batches_do_not_matter(vdp):
    scenario = scenario_from_dict(vdp)
    result = sj.validate(scenario, samples=10, seed=1, batch=4)  # 3 batches, the last padded
    whole = sj.validate(scenario, samples=10, seed=1, batch=10)
    np.testing.assert_array_equal(result.cost, whole.cost)
    system, params, x0, config = build_closed_loop(scenario, nominal_model=True)
    gains = scenario.controller.gains
    for j in (0, 9):
        drawn = params._replace(**{k: v[j] for k, v in result.parameters.items()})
        sol = sj.simulate(system, gains, drawn, jnp.asarray(x0), config, save_trace=False)
        cost = float(objective_value(sol.metrics, "ise", {}, config.t1))
        assert result.cost[j] == pytest.approx(cost, rel=1e-12)
        assert result.metrics["ise"][j] == pytest.approx(float(sol.metrics["ise"]), rel=1e-12)
    assert set(result.metrics) == set(REPORTED_METRICS)
    assert not result.diverged.any()
    other = sj.validate(scenario, samples=10, seed=2, batch=10)
    assert not np.any(np.isin(other.parameters["mu"], result.parameters["mu"]))


def test_constraints_report_the_fraction_met(vdp):
    scenario = scenario_from_dict(vdp)
    median = float(np.median(sj.validate(scenario, samples=10, seed=1, batch=10).metrics["ise"]))
    vdp["tuning"]["constraints"] = {"ise": median, "max_abs_u": 1e6}
    result = sj.validate(scenario_from_dict(vdp), samples=10, seed=1, batch=10)
    np.testing.assert_array_equal(result.meets["ise"], result.metrics["ise"] <= median)
    assert result.meets["max_abs_u"].all()
    summary = result.summary()
    assert summary["constraints"]["ise"]["fraction_met"] == np.mean(
        result.metrics["ise"] <= median
    )
    assert summary["fraction_meeting_all"] == summary["constraints"]["ise"]["fraction_met"]
    assert summary["cost"] == percentiles(result.cost)


def test_diverging_samples_are_counted_not_raised(vdp):
    # A relative std of 0.9 on mu draws some strongly negative damping (mu < -1 in 13 % of the
    # draws): those rollouts diverge.
    vdp["robust"] = {"distribution": {"mu": {"kind": "normal", "std": 0.9}}}
    vdp["controller"]["gains"] = {"lam": 0.5, "k": 0.5, "eps": 1.0}
    vdp["simulation"]["t1"] = 3.0
    vdp["tuning"]["constraints"] = {"max_abs_u": 1e6}
    result = sj.validate(scenario_from_dict(vdp), samples=40, seed=0, batch=40)
    diverged = result.diverged
    assert 0 < diverged.sum() < 40
    assert np.all(np.isinf(result.cost[diverged])) and np.all(np.isfinite(result.cost[~diverged]))
    assert not result.meets["max_abs_u"][diverged].any()
    summary = result.summary()
    assert summary["diverged"] == int(diverged.sum())
    assert summary["cost"]["max"] == np.inf


def test_percentiles_are_sample_values():
    values = np.array([3.0, 1.0, np.inf, 2.0])
    p = percentiles(values)
    assert p["p5"] == 1.0 and p["p50"] == 2.0 and p["p95"] == np.inf and p["max"] == np.inf


def test_at_the_nominal_parameters_a_sample_costs_what_tuning_charges(vdp):
    # With sensor noise: the cost is the mean over the same realisations as the tuning
    # cost's, each constrained metric the worst of them.
    from smcjax._tuning.cost import make_cost, measure_cost
    from smcjax._tuning.validate import measure_batch, sample_measure

    vdp["sensor"] = {"noise": {"x1": 1e-3}, "seed": 3, "noise_seeds": 3}
    vdp["tuning"]["constraints"] = {"max_abs_u": 150.0}
    scenario = scenario_from_dict(vdp)
    measure, vector = sample_measure(scenario)
    nominal = jax.tree.map(lambda v: jnp.asarray([v, v]), measure.params)
    out = measure_batch(measure, vector, nominal)
    cost, values, _ = measure_cost(make_cost(scenario), vector)
    assert float(out["cost"][0]) == float(cost)
    assert float(out["max_abs_u"][1]) == float(values[0])
