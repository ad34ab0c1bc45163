"""Sensitivity (``smcjax.sensitivity``): Jansen's Sobol estimators against the Ishigami
function's analytic indices, the indices of a rollout cost that depends on one of its
parameters only, and the local derivatives against central differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._spec.schema import scenario_from_dict
from smcjax._tuning.validate import sample_measure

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
    "tuning": {"bounds": {"Kp": [1.0, 1000.0], "k": [1.0, 500.0]}},
}


def _ishigami(x, a=7.0, b=0.1):
    return np.sin(x[..., 0]) + a * np.sin(x[..., 1]) ** 2 + b * x[..., 2] ** 4 * np.sin(x[..., 0])


def _ishigami_indices(a=7.0, b=0.1):
    """The analytic first-order and total indices (Ishigami and Homma 1990)."""
    v1 = 0.5 * (1 + b * np.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * np.pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v


def test_the_estimators_find_the_ishigami_indices():
    n, k = 20_000, 3
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-np.pi, np.pi, (2, n, k))
    mixed = np.stack([np.where(np.arange(k) == i, b, a) for i in range(k)])
    result = sj.sobol_indices(_ishigami(a), _ishigami(b), _ishigami(mixed), resamples=300)
    first, total = _ishigami_indices()
    # The analytic values lie inside the 95 % bootstrap intervals, which are narrow.
    assert np.all((result.first_ci[:, 0] <= first) & (first <= result.first_ci[:, 1]))
    assert np.all((result.total_ci[:, 0] <= total) & (total <= result.total_ci[:, 1]))
    assert np.all(np.diff(result.total_ci, axis=1) < 0.05)
    assert result.names == ("x0", "x1", "x2") and result.dropped == 0


def test_an_input_the_function_ignores_has_indices_zero_and_a_lone_one_one():
    rng = np.random.default_rng(1)
    a, b = rng.random((2, 64, 2))
    f = lambda x: np.exp(x[..., 0])  # noqa: E731
    mixed = np.stack([np.where(np.arange(2) == i, b, a) for i in range(2)])
    result = sj.sobol_indices(f(a), f(b), f(mixed), ["on", "off"])
    assert result.total[1] == 0.0  # f_AB = f_A for the ignored input
    np.testing.assert_allclose(result.first, [1.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(result.total, [1.0, 0.0], rtol=0, atol=1e-15)


def test_rows_with_a_non_finite_cost_are_left_out_and_counted():
    rng = np.random.default_rng(2)
    a, b = rng.random((2, 50, 2))
    f = lambda x: x[..., 0] + 0.5 * x[..., 1]  # noqa: E731
    mixed = np.stack([np.where(np.arange(2) == i, b, a) for i in range(2)])
    f_a = f(a)
    f_a[[3, 7]] = np.inf
    result = sj.sobol_indices(f_a, f(b), f(mixed))
    keep = np.ones(50, bool)
    keep[[3, 7]] = False
    clean = sj.sobol_indices(f(a)[keep], f(b)[keep], f(mixed)[:, keep])
    assert result.dropped == 2 and result.samples == 50
    np.testing.assert_array_equal(result.total, clean.total)


def test_sobol_indices_of_a_cost_that_depends_on_one_parameter_only():
    # The pendulum's true g_min never enters the dynamics (the controller's model keeps the
    # nominal one): the cost depends on the pendulum mass m alone.
    data = {
        **PENDULUM,
        "robust": {
            "distribution": {
                "m": {"kind": "normal", "std": 0.1},
                "g_min": {"kind": "uniform", "rel": 0.5},
            }
        },
    }
    result = sj.sensitivity(scenario_from_dict(data), samples=32, local=False)
    indices = result.sobol
    assert indices is not None
    assert indices.names == ("m", "g_min")
    assert indices.total[0] > 0.95 and indices.total[1] < 0.05
    assert indices.first[0] > 0.95 and abs(indices.first[1]) < 0.05
    assert result.summary()["sobol"]["rollouts"] == 32 * 4


def test_local_derivatives_are_the_central_differences(vdp):
    scenario = scenario_from_dict(vdp)
    result = sj.sensitivity(scenario, sobol=False, metrics=("cost", "ise"))
    assert result.sobol is None and set(result.d_metrics_d_gains) == {"cost", "ise"}
    measure, vector = sample_measure(scenario)
    params, h = measure.params, 1e-6
    # Every perturbed point in one jitted vmap: a parameter, then a gain, up and down.
    points = []
    for name in params._fields[:2]:
        for sign in (1.0, -1.0):
            points.append((vector, params._replace(**{name: getattr(params, name) + sign * h})))
    steps = [h * float(g) for g in vector]
    for i, step in enumerate(steps):
        for sign in (1.0, -1.0):
            points.append((vector.at[i].add(sign * step), params))
    vectors = jnp.stack([p[0] for p in points])
    stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *[p[1] for p in points])
    out = jax.jit(jax.vmap(measure))(vectors, stacked)
    cost, ise = np.asarray(out["cost"]), np.asarray(out["ise"])
    for j, name in enumerate(params._fields[:2]):
        central = (cost[2 * j] - cost[2 * j + 1]) / (2 * h)
        assert result.d_cost_d_params[name] == pytest.approx(central, rel=1e-6)
        value = float(getattr(params, name))
        assert result.elasticities[name] == pytest.approx(value * central / result.cost, rel=1e-6)
    for i, name in enumerate(measure.names):
        row = 4 + 2 * i
        central = (ise[row] - ise[row + 1]) / (2 * steps[i])
        assert result.d_metrics_d_gains["ise"][name] == pytest.approx(central, rel=1e-6)
