"""Modified PSO (2.33)-(2.35): schedules, behaviour as published, subswarms, chunked runs."""

import jax

jax.config.update("jax_enable_x64", True)

from functools import cache, partial  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from smcjax.optim import (  # noqa: E402
    MPSO,
    Bounds,
    SwarmState,
    mpso_cognitive,
    mpso_inertia,
    mpso_social,
)

BOUNDS = Bounds(-5 * np.ones(5), 5 * np.ones(5))
THESIS = dict(num_particles=50, num_subswarms=5, num_iterations=90, bounds=BOUNDS)
PUBLISHED = MPSO(**THESIS, random_factors=False)  # no random factors, as printed
RANDOMISED = MPSO(**THESIS, random_factors=True)
SEEDS = tuple(range(8))


def sphere(x):
    return jnp.sum(x**2, axis=-1)


def max_norm(x):
    """Fitness whose value does not depend on how XLA orders a reduction."""
    return jnp.max(jnp.abs(x - 1.0), axis=-1)


def test_schedule_values():
    i = jnp.arange(91)
    w, c1, c2 = mpso_inertia(i, 90), mpso_cognitive(i), mpso_social(i)
    assert float(w[0]) == 1.0 and float(c1[0]) == 1.0
    np.testing.assert_allclose(c2[0], 1.0 / 1.05, rtol=1e-15)
    np.testing.assert_allclose(w[90], 2.0 - (1.0 + 1.0 / 180.0) ** 90, rtol=1e-15)
    assert abs(float(w[90]) - 0.35356) < 1e-5
    assert abs(float(c1[90]) - np.exp(-4.5)) < 1e-15
    assert abs(float(c2[90]) - 16.3642) < 1e-4
    assert np.all(np.diff(w) < 0) and np.all(np.diff(c1) < 0) and np.all(np.diff(c2) > 0)
    assert float(mpso_social(200)) < 20.0  # tends to 1 / 0.05 = 20
    # The usual stability condition c1 + c2 < 2 (1 + w) first fails at iteration 29.
    unstable = np.asarray(c1 + c2 >= 2.0 * (1.0 + w))
    assert np.flatnonzero(unstable)[0] == 29 and np.all(unstable[29:])
    np.testing.assert_array_equal(PUBLISHED.coefficients(jnp.asarray(90)), (w[90], c1[90], c2[90]))


@partial(jax.jit, static_argnums=(0, 1))
def run_seed(opt, fitness_fn, seed):
    return opt.run(jax.random.key(seed), fitness_fn)


def test_published_mpso_on_sphere_improves_then_oscillates():
    """As printed (no random factors) MPSO improves quickly, then stalls in a limit cycle.

    Observed over seeds 0-49: median best 9.4 at the first evaluation, 0.21 after 10
    iterations, 0.048 (max 0.18) after 90, with no improvement after iteration 32; standard
    PSO in the same setting (50 particles, 5 subswarms, 90 iterations) reaches 2.6e-9 (max
    7.6e-9). From iteration 29 on the schedule is outside the stability region: particles
    overshoot their attractor and hop across it by the velocity limit, ending a median
    0.48-0.50 max_velocity from the global best in every coordinate.
    """
    for seed in SEEDS:
        state, history = run_seed(PUBLISHED, sphere, seed)
        assert float(state.best_fitness) < 0.5
        assert float(state.best_fitness) < float(history[0]) / 10.0
        assert float(history[45]) == float(history[-1])  # stalled
        distance = np.median(np.abs(state.position - state.best_position))
        max_velocity = float(PUBLISHED.max_velocity[0])
        assert 0.25 * max_velocity < distance < max_velocity


def test_randomised_mpso_vmapped_over_seeds():
    """With r1, r2 (random_factors=True): observed median 0.12, max 0.25 over seeds 0-49."""
    seeds = jnp.asarray(SEEDS)
    states, histories = jax.jit(
        jax.vmap(lambda seed: RANDOMISED.run(jax.random.key(seed), sphere))
    )(seeds)
    assert histories.shape == (len(SEEDS), 90) and states.position.shape == (len(SEEDS), 50, 5)
    assert np.all(states.best_fitness < 0.5)
    assert np.all(states.best_fitness < histories[:, 0] / 10.0)
    single, _ = run_seed(RANDOMISED, sphere, SEEDS[3])
    np.testing.assert_allclose(states.position[3], single.position, rtol=1e-12, atol=1e-12)


@partial(jax.jit, static_argnums=(0, 2))
def run_from(opt, key, num_iterations, state):
    return opt.run(key, max_norm, num_iterations, state)


KEY = jax.random.key(2024)


@cache
def uninterrupted():
    """One jitted scan of 90 iterations of the thesis setting with random factors."""
    start = jax.jit(RANDOMISED.init)(jax.random.split(KEY)[0])
    return start, *run_from(RANDOMISED, KEY, 90, start)


def test_nine_chunks_of_ten_equal_one_scan_of_ninety():
    start, final, history = uninterrupted()
    state, chunk_histories = start, []
    for _ in range(9):
        state, chunk_history = run_from(RANDOMISED, KEY, 10, state)
        chunk_histories.append(chunk_history)
    for name in SwarmState._fields:
        np.testing.assert_array_equal(getattr(state, name), getattr(final, name))
    np.testing.assert_array_equal(np.concatenate(chunk_histories), history)


def test_loop_of_jitted_tell_equals_scan_and_regroups_every_ten():
    """The caller may jit tell and the batched fitness separately; keys as run draws them."""
    start, final, history = uninterrupted()
    tell, ask, fitness_fn = jax.jit(RANDOMISED.tell), jax.jit(RANDOMISED.ask), jax.jit(max_norm)
    key_iterations = jax.random.split(KEY)[1]
    state, groupings = start, [np.asarray(start.subswarm)]
    for i in range(90):
        state = tell(jax.random.fold_in(key_iterations, i), state, fitness_fn(ask(state)))
        assert float(state.best_fitness) == float(history[i])
        groupings.append(np.asarray(state.subswarm))
    for name in SwarmState._fields:
        np.testing.assert_array_equal(getattr(state, name), getattr(final, name))
    # The grouping used by the move of iteration i is redrawn exactly at i = 10, 20, ..., 80.
    changed = [i for i in range(90) if not np.array_equal(groupings[i + 1], groupings[i])]
    assert changed == list(range(10, 90, 10))
    for grouping in groupings:
        np.testing.assert_array_equal(np.bincount(grouping, minlength=5), 10)


def test_one_move_follows_equation_2_33():
    """Second iteration of published MPSO against a NumPy transcription of (2.33) and (2.32)."""
    tell = jax.jit(PUBLISHED.tell)
    state = jax.jit(PUBLISHED.init)(jax.random.key(5))
    fitness = np.random.default_rng(5).uniform(size=(2, 50))
    state = tell(jax.random.key(6), state, fitness[0])
    moved = tell(jax.random.key(7), state, fitness[1])

    x, v = np.asarray(state.position), np.asarray(state.velocity)
    improved = fitness[1] < np.asarray(state.personal_best_fitness)
    p_best = np.where(improved[:, None], x, state.personal_best_position)
    p_fitness = np.where(improved, fitness[1], state.personal_best_fitness)
    group = np.asarray(state.subswarm)
    leaders = {s: np.flatnonzero(group == s)[np.argmin(p_fitness[group == s])] for s in range(5)}
    attractor = p_best[[leaders[s] for s in group]]
    w, c1, c2 = mpso_inertia(1, 90), mpso_cognitive(1), mpso_social(1)
    limit = 0.2 * 10.0
    expected_v = np.clip(w * v + c1 * (p_best - x) + c2 * (attractor - x), -limit, limit)
    expected_x = x + expected_v
    above, below = expected_x > 5.0, expected_x < -5.0
    expected_x = np.where(
        above, 10.0 - expected_x, np.where(below, -10.0 - expected_x, expected_x)
    )
    expected_v = np.where(above | below, -expected_v, expected_v)
    np.testing.assert_allclose(moved.position, expected_x, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(moved.velocity, expected_v, rtol=1e-13, atol=1e-13)
    assert int(moved.iteration) == 2
    assert float(moved.best_fitness) == p_fitness.min()
    np.testing.assert_array_equal(moved.best_position, p_best[np.argmin(p_fitness)])


def test_subswarm_bests_single_swarm_and_failed_subswarm():
    positions = jnp.arange(12.0).reshape(6, 2)
    fitness = jnp.array([3.0, jnp.inf, 1.0, jnp.inf, jnp.inf, 2.0])
    single = MPSO(num_particles=6, num_iterations=5, bounds=BOUNDS)
    gbest = jax.jit(single._subswarm_bests)(positions, fitness, jnp.zeros(6, dtype=jnp.int32))
    np.testing.assert_array_equal(gbest, np.broadcast_to(positions[2], (6, 2)))
    three = MPSO(num_particles=6, num_subswarms=3, num_iterations=5, bounds=BOUNDS)
    subswarm = jnp.array([2, 1, 0, 1, 2, 0], dtype=jnp.int32)
    # Subswarm 1 (particles 1 and 3) has no finite fitness: its first member leads it.
    lbest = jax.jit(three._subswarm_bests)(positions, fitness, subswarm)
    np.testing.assert_array_equal(lbest, positions[jnp.array([0, 1, 2, 1, 0, 2])])
