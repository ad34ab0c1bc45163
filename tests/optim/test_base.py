"""Boundary handling, NaN rule and state (de)serialisation (the box: ``test_bounds.py``)."""

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from smcjax._spec.errors import ConfigError  # noqa: E402
from smcjax.optim import (  # noqa: E402
    MPSO,
    PSO,
    Bounds,
    SwarmState,
    state_from_dict,
    state_to_dict,
)
from smcjax.optim.base import apply_boundary, sanitise_fitness  # noqa: E402

NUM_DIMS = 3
HYPOTHESIS = settings(max_examples=25, deadline=None, database=None)


@st.composite
def boxes(draw):
    """A random box of NUM_DIMS dimensions, some of them log-scale."""
    lower, upper, log_scale = [], [], []
    for _ in range(NUM_DIMS):
        if draw(st.booleans()):
            low = draw(st.floats(1e-4, 1e2))
            lower.append(low)
            upper.append(low * 10.0 ** draw(st.floats(0.05, 6.0)))
            log_scale.append(True)
        else:
            low = draw(st.floats(-1e2, 1e2))
            lower.append(low)
            upper.append(low + draw(st.floats(1e-3, 1e3)))
            log_scale.append(False)
    return np.array(lower), np.array(upper), np.array(log_scale)


def test_sanitise_fitness():
    fitness = jnp.array([1.0, jnp.nan, jnp.inf, -jnp.inf, -2.0])
    np.testing.assert_array_equal(sanitise_fitness(fitness), [1.0, np.inf, np.inf, np.inf, -2.0])


def test_reflect_and_clip_examples():
    lower, upper = jnp.array([0.0]), jnp.array([1.0])
    cases = [  # position, velocity -> reflected position, velocity
        (0.5, 0.3, 0.5, 0.3),  # inside: untouched
        (1.25, 0.5, 0.75, -0.5),  # one reflection at the upper limit
        (-0.25, -0.5, 0.25, 0.5),  # one reflection at the lower limit
        (2.25, 2.0, 0.25, 2.0),  # two reflections: velocity sign restored
        (-1.75, -3.0, 0.25, -3.0),  # two reflections
        (-2.25, -3.0, 0.25, 3.0),  # three reflections
    ]
    for position, velocity, expected_position, expected_velocity in cases:
        new_position, new_velocity = apply_boundary(
            jnp.array([position]), jnp.array([velocity]), lower, upper, "reflect"
        )
        np.testing.assert_allclose(new_position, [expected_position], atol=1e-12)
        np.testing.assert_array_equal(new_velocity, [expected_velocity])
    new_position, new_velocity = apply_boundary(
        jnp.array([1.5, 0.5, -0.2]), jnp.array([0.7, 0.1, -0.3]), lower, upper, "clip"
    )
    np.testing.assert_array_equal(new_position, [1.0, 0.5, 0.0])
    np.testing.assert_array_equal(new_velocity, [0.0, 0.1, 0.0])
    with pytest.raises(ConfigError, match="unknown mode"):
        apply_boundary(jnp.zeros(1), jnp.zeros(1), lower, upper, "wrap")


apply_boundary_jit = jax.jit(apply_boundary, static_argnums=4)


@pytest.mark.parametrize("mode", ["clip", "reflect"])
@HYPOTHESIS
@given(box=boxes(), excursion=st.floats(-1e3, 1e3), seed=st.integers(0, 2**31 - 1))
def test_apply_boundary_ends_inside(mode, box, excursion, seed):
    """Points up to a thousand box widths outside (many reflections) end inside the box."""
    lower, upper, _ = box
    width = upper - lower
    unit = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(16, NUM_DIMS))
    unit[:4] *= 0.5 / max(abs(excursion), 1.0)  # a few points inside the box
    position = jnp.asarray(lower + width * (0.5 + excursion * unit))
    velocity = jnp.asarray(unit)
    new_position, new_velocity = apply_boundary_jit(
        position, velocity, jnp.asarray(lower), jnp.asarray(upper), mode
    )
    assert np.all(new_position >= lower) and np.all(new_position <= upper)
    inside = (position >= lower) & (position <= upper)
    np.testing.assert_array_equal(new_position[inside], position[inside])
    np.testing.assert_array_equal(new_velocity[inside], velocity[inside])
    if mode == "clip":
        np.testing.assert_array_equal(new_velocity[~inside], 0.0)
    else:
        np.testing.assert_array_equal(np.abs(new_velocity), np.abs(velocity))


def _positions_along_run(opt, key, direction):
    """Final state and, per iteration, asked positions, new positions and velocities."""

    def fitness_fn(x):
        # A linear slope pushes the swarm into a corner; every third particle fails.
        value = -(x / (opt.bounds.upper - opt.bounds.lower)) @ direction
        return jnp.where(jnp.arange(x.shape[0]) % 3 == 0, jnp.nan, value)

    def iterate(state, key_iteration):
        x = opt.ask(state)
        state = opt.tell(key_iteration, state, fitness_fn(x))
        return state, (x, state.position, state.velocity)

    key_init, key_iterations = jax.random.split(key)
    return jax.lax.scan(iterate, opt.init(key_init), jax.random.split(key_iterations, 25))


_positions_along_run_jit = eqx.filter_jit(_positions_along_run)

OPTIMISER_CASES = [  # class, boundary, velocity limit, random factors
    (PSO, "reflect", 2.5, True),  # a limit above the range forces repeated reflections
    (MPSO, "clip", 0.2, False),  # MPSO as published: unstable, held by the limits
    (MPSO, "reflect", 0.2, True),
]


@pytest.mark.parametrize(("cls", "boundary", "velocity_limit", "random_factors"), OPTIMISER_CASES)
@settings(max_examples=15, deadline=None, database=None)
@given(box=boxes(), seed=st.integers(0, 2**31 - 1))
def test_swarm_never_leaves_bounds(cls, boundary, velocity_limit, random_factors, box, seed):
    lower, upper, log_scale = box
    bounds = Bounds(lower, upper, log_scale=log_scale)
    opt = cls(
        num_particles=12,
        num_subswarms=3,
        num_iterations=25,
        bounds=bounds,
        regroup_every=5,
        velocity_limit=velocity_limit,
        boundary=boundary,
        random_factors=random_factors,
    )
    direction = jnp.asarray(np.random.default_rng(seed).normal(size=NUM_DIMS))
    state, (asked, position, velocity) = _positions_along_run_jit(
        opt, jax.random.key(seed), direction
    )
    assert np.all(asked >= lower) and np.all(asked <= upper)
    assert np.all(position >= bounds.search_lower) and np.all(position <= bounds.search_upper)
    assert np.all(np.abs(velocity) <= opt.max_velocity)
    assert np.all(state.best_position >= lower) and np.all(state.best_position <= upper)
    assert np.isfinite(state.best_fitness)


def test_state_round_trip(tmp_path):
    opt = PSO(
        num_particles=6, num_iterations=4, bounds=Bounds([1e-3, -1.0], [1e2, 1.0], [True, False])
    )
    state, _ = jax.jit(lambda key: opt.run(key, lambda x: jnp.sum(x**2, axis=-1)))(
        jax.random.key(3)
    )
    path = tmp_path / "state.npz"
    np.savez(path, **state_to_dict(state))
    with np.load(path) as saved:
        restored = state_from_dict(saved)
    assert isinstance(restored, SwarmState)
    for name in SwarmState._fields:
        original, copy = getattr(state, name), getattr(restored, name)
        assert original.dtype == copy.dtype and original.shape == copy.shape, name
        np.testing.assert_array_equal(original, copy)
    assert restored.iteration.dtype == jnp.int32 and restored.subswarm.dtype == jnp.int32
    incomplete = state_to_dict(state)
    del incomplete["velocity"]
    with pytest.raises(ConfigError, match="missing fields \\['velocity'\\]"):
        state_from_dict(incomplete)
