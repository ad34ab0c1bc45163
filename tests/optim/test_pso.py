"""Standard PSO (2.31)-(2.32): convergence, NaN rule, log-scale search, reproducibility, resume."""

import jax

jax.config.update("jax_enable_x64", True)

from functools import partial  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from smcjax._spec.errors import ConfigError  # noqa: E402
from smcjax.optim import (  # noqa: E402
    PSO,
    Bounds,
    SwarmState,
    linear_inertia,
    state_from_dict,
    state_to_dict,
)

SEEDS = (0, 1, 2)
SPHERE_PSO = PSO(
    num_particles=30, num_iterations=300, bounds=Bounds(-5 * np.ones(5), 5 * np.ones(5))
)


def sphere(x):
    return jnp.sum(x**2, axis=-1)


def rosenbrock(x):
    return jnp.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=-1)


@partial(jax.jit, static_argnums=(0, 1))
def run_seed(opt, fitness_fn, seed):
    """One full run; compiled once per optimiser and fitness, the seed is traced."""
    return opt.run(jax.random.key(seed), fitness_fn)


def run_seeds(opt, fitness_fn, seeds=SEEDS):
    """Independent runs stacked along a leading axis."""
    runs = [run_seed(opt, fitness_fn, seed) for seed in seeds]
    return jax.tree.map(lambda *leaves: np.stack(leaves), *runs)


def test_linear_inertia():
    np.testing.assert_allclose(linear_inertia(0, 300, 0.9, 0.4), 0.9)
    np.testing.assert_allclose(linear_inertia(150, 300, 0.9, 0.4), 0.65)
    np.testing.assert_allclose(linear_inertia(300, 300, 0.9, 0.4), 0.4)
    np.testing.assert_allclose(linear_inertia(jnp.arange(3), 2, 0.7, 0.7), [0.7, 0.7, 0.7])


def test_validation():
    bounds = Bounds(-np.ones(2), np.ones(2))
    with pytest.raises(ConfigError, match="multiple of num_subswarms"):
        PSO(num_particles=10, num_subswarms=3, num_iterations=5, bounds=bounds)
    with pytest.raises(ConfigError, match="unknown boundary"):
        PSO(num_particles=10, num_iterations=5, bounds=bounds, boundary="wrap")
    with pytest.raises(ConfigError, match="velocity_limit"):
        PSO(num_particles=10, num_iterations=5, bounds=bounds, velocity_limit=0.0)
    opt = PSO(num_particles=10, num_iterations=5, bounds=bounds)
    state = jax.eval_shape(opt.init, jax.random.key(1))
    with pytest.raises(ConfigError, match="fitness must have shape"):
        jax.eval_shape(opt.tell, jax.random.key(0), state, jnp.zeros(9))


def test_sphere_5d_converges_below_1e_minus_6():
    state, history = run_seeds(SPHERE_PSO, sphere)
    # Observed over seeds 0-19: median 3e-5 after 100 iterations, 4e-15 after 200, 1e-32 after 300.
    assert np.all(history[:, 199] < 1e-6)
    assert np.all(state.best_fitness < 1e-6)
    assert np.all(np.abs(state.best_position) < 1e-3)
    assert np.all(np.diff(history, axis=1) <= 0.0)  # the global best never gets worse


def test_rosenbrock_2d_reaches_one_one():
    opt = PSO(
        num_particles=30,
        num_subswarms=3,
        num_iterations=300,
        bounds=Bounds(-2 * np.ones(2), 2 * np.ones(2)),
    )
    state, _ = run_seeds(opt, rosenbrock)
    assert np.all(state.best_fitness < 1e-6)
    np.testing.assert_allclose(state.best_position, 1.0, atol=1e-2)


def half_failing_sphere(x):
    """Sphere, but particles 0, 4, 8, ... return NaN and 2, 6, 10, ... return -inf."""
    index = jnp.arange(x.shape[0])
    value = jnp.where(index % 4 == 0, jnp.nan, sphere(x))
    return jnp.where(index % 4 == 2, -jnp.inf, value)


def test_nan_and_infinite_fitness_never_become_best():
    opt = PSO(
        num_particles=40,
        num_subswarms=4,
        num_iterations=300,
        bounds=Bounds(-5 * np.ones(5), 5 * np.ones(5)),
    )
    state, history = run_seeds(opt, half_failing_sphere)
    assert np.all(np.isfinite(history))
    assert np.all(np.isfinite(state.best_position))
    assert np.all(state.best_fitness < 1e-6)
    failed = np.arange(opt.num_particles) % 2 == 0
    assert np.all(np.isinf(state.personal_best_fitness[:, failed]))
    assert np.all(np.isfinite(state.personal_best_fitness[:, ~failed]))


LOG_BOUNDS = Bounds([1e-3, 1e-2, -10.0], [1e3, 1e4, 10.0], log_scale=[True, True, False])
LOG_TARGET = jnp.array([0.05, 250.0, -3.0])


def log_distance(x):
    """Squared distance to LOG_TARGET in decades for the log dimensions, plainly for the third."""
    z, target = LOG_BOUNDS.to_search_space(x), LOG_BOUNDS.to_search_space(LOG_TARGET)
    return jnp.sum((z - target) ** 2, axis=-1)


def test_log_scale_search_and_bit_reproducibility():
    opt = PSO(num_particles=20, num_iterations=150, bounds=LOG_BOUNDS, boundary="clip")
    first, history = run_seeds(opt, log_distance)
    np.testing.assert_allclose(first.best_position, np.broadcast_to(LOG_TARGET, (3, 3)), rtol=1e-4)
    # An equal optimiser built anew and the same seeds: the same result bit for bit.
    twin = PSO(num_particles=20, num_iterations=150, bounds=LOG_BOUNDS, boundary="clip")
    again, history_again = run_seeds(twin, log_distance)
    for name in SwarmState._fields:
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    np.testing.assert_array_equal(history, history_again)
    other, _ = run_seeds(opt, log_distance, seeds=(100,))
    assert not np.array_equal(other.position[0], first.position[0])


@partial(jax.jit, static_argnums=(0, 2))
def run_from(opt, key, num_iterations, state):
    return opt.run(key, sphere, num_iterations, state)


def test_resume_from_saved_state_equals_uninterrupted(tmp_path):
    key = jax.random.key(SEEDS[0])
    uninterrupted, history = run_seed(SPHERE_PSO, sphere, SEEDS[0])
    # jitted like the init inside run_seed: eager and jitted arithmetic may round differently
    start = jax.jit(SPHERE_PSO.init)(jax.random.split(key)[0])
    halfway, first_half = run_from(SPHERE_PSO, key, 150, start)
    np.savez(tmp_path / "swarm.npz", **state_to_dict(halfway))
    with np.load(tmp_path / "swarm.npz") as saved:
        restored = state_from_dict(saved)
    resumed, second_half = run_from(SPHERE_PSO, key, 150, restored)
    for name in SwarmState._fields:
        np.testing.assert_array_equal(getattr(resumed, name), getattr(uninterrupted, name))
    np.testing.assert_array_equal(np.concatenate([first_half, second_half]), history)
    assert int(resumed.iteration) == 300
