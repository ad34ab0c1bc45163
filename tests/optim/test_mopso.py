"""MOPSO: constrained domination, the non-dominated filter, crowding distance and the archive
against brute-force references; a run's archive on a known front, its determinism and its
chunked equivalence."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from float_strategies import normal_floats
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax._spec.errors import ConfigError
from smcjax.optim import MOPSO, Bounds, crowding_distance, dominates, non_dominated
from smcjax.optim.mopso import sanitise_objectives, update_archive

QUICK = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
# Every set is padded to N rows (the padding invalid), so each jitted function compiles once.
N = 12
# Few distinct values, so that ties, duplicates and equal violations occur often.
VALUES = st.sampled_from([0.0, 1.0, 2.0, 3.0, math.inf])
VIOLATION = st.sampled_from([0.0, 0.0, 0.5, 1.0])


def sets(m: int):
    row = st.tuples(st.lists(VALUES, min_size=m, max_size=m), VIOLATION)
    return st.lists(row, min_size=1, max_size=12)


def reference_dominates(a, va, b, vb) -> bool:
    """Deb's constrained domination, written out."""
    if va == 0 and vb > 0:
        return True
    if va > 0 and vb > 0:
        return va < vb
    if va > 0:
        return False
    return all(x <= y for x, y in zip(a, b, strict=True)) and any(
        x < y for x, y in zip(a, b, strict=True)
    )


def arrays(rows):
    f = np.asarray([r[0] for r in rows], dtype=float)
    v = np.asarray([r[1] for r in rows], dtype=float)
    return f, v


def padded(f, v):
    """``(f, v, valid)`` padded to N rows (+inf, invalid)."""
    n, m = f.shape
    f = np.concatenate([f, np.full((N - n, m), np.inf)])
    v = np.concatenate([v, np.full(N - n, np.inf)])
    return jnp.asarray(f), jnp.asarray(v), jnp.asarray(np.arange(N) < n)


_dominates = jax.jit(lambda f, v: dominates(f[:, None], v[:, None], f[None, :], v[None, :]))
_sanitise = jax.jit(sanitise_objectives)
_non_dominated = jax.jit(non_dominated)
_crowding = jax.jit(crowding_distance)
ARCHIVE = 4
_update = jax.jit(lambda archive, pool: update_archive(archive, pool, ARCHIVE))


@QUICK
@given(sets(2))
def test_dominates_is_debs_constrained_domination(rows):
    f, v = arrays(rows)
    got = np.asarray(_dominates(*padded(f, v)[:2]))
    for i in range(len(rows)):
        for j in range(len(rows)):
            assert got[i, j] == reference_dominates(f[i], v[i], f[j], v[j])


@QUICK
@given(sets(3))
def test_non_dominated_keeps_one_of_each_undominated_finite_member(rows):
    f, v = arrays(rows)
    f, v = (np.asarray(x)[: len(rows)] for x in _sanitise(*padded(f, v)[:2]))
    mask = np.asarray(_non_dominated(*padded(f, v)))
    assert not np.any(mask[len(rows) :])
    for i in range(len(f)):
        finite = bool(np.all(np.isfinite(f[i])))
        beaten = any(reference_dominates(f[j], v[j], f[i], v[i]) for j in range(len(f)))
        repeat = any(np.array_equal(f[j], f[i]) and v[j] == v[i] for j in range(i))
        assert mask[i] == (finite and not beaten and not repeat)


@QUICK
@given(
    st.lists(
        # Without subnormal values: XLA:CPU flushes them to zero (a span of 1e-313 is 0 there).
        st.tuples(normal_floats(0, 10), normal_floats(0, 10)),
        min_size=1,
        max_size=N,
        unique=True,
    ),
    st.lists(st.booleans(), min_size=N, max_size=N),
)
def test_crowding_distance_is_deb_et_al_2002(points, member):
    f = np.asarray(points + [(0.0, 0.0)] * (N - len(points)), dtype=float)
    mask = np.asarray(member) & (np.arange(N) < len(points))
    got = np.asarray(_crowding(jnp.asarray(f), jnp.asarray(mask)))
    assert np.all(got[~mask] == 0.0)
    idx = np.flatnonzero(mask)
    expected = np.zeros(len(f))
    for k in range(f.shape[1]):
        order = idx[np.argsort(f[idx, k], kind="stable")]
        span = f[order[-1], k] - f[order[0], k] if len(order) else 0.0
        for r, i in enumerate(order):
            if r == 0 or r == len(order) - 1:
                expected[i] += math.inf
            elif span > 0:
                expected[i] += (f[order[r + 1], k] - f[order[r - 1], k]) / span
    np.testing.assert_allclose(got[idx], expected[idx], rtol=1e-12)


@QUICK
@given(sets(2))
def test_the_archive_holds_the_pools_front_capped_by_crowding(rows):
    size = ARCHIVE
    f, v, valid_pool = padded(*arrays(rows))
    f, v = _sanitise(f, v)
    position = jnp.arange(N, dtype=float)[:, None]
    empty = (
        jnp.zeros((size, 1)),
        jnp.full((size, 2), jnp.inf),
        jnp.full((size,), jnp.inf),
        jnp.zeros((size,), bool),
    )
    pos, obj, vio, valid = (np.asarray(x) for x in _update(empty, (position, f, v, valid_pool)))
    front = np.asarray(_non_dominated(f, v, valid_pool))
    members = int(valid.sum())
    assert members == min(size, int(front.sum()))
    assert np.all(valid[:members]) and not np.any(valid[members:])  # members first
    kept = pos[:members, 0].astype(int)
    assert len(set(kept)) == members and all(front[kept])
    np.testing.assert_array_equal(obj[:members], np.asarray(f)[kept])
    if members < front.sum():  # truncated: the dropped are no less crowded than the kept
        cd = np.asarray(_crowding(f, jnp.asarray(front)))
        dropped = [i for i in np.flatnonzero(front) if i not in kept]
        assert cd[dropped].max() <= cd[kept].min()


def zdt1(x):
    f1 = x[:, 0]
    g = 1.0 + 9.0 * jnp.mean(x[:, 1:], axis=1)
    return jnp.stack([f1, g * (1.0 - jnp.sqrt(f1 / g))], axis=1), jnp.zeros(x.shape[0])


@pytest.fixture(scope="module")
def zdt_run():
    opt = MOPSO(num_particles=20, num_iterations=30, bounds=Bounds(np.zeros(3), np.ones(3)),
                archive_size=30)  # fmt: skip
    run = jax.jit(lambda key: opt.run(key, zdt1))
    return opt, run, run(jax.random.PRNGKey(0))


def test_a_run_approaches_a_known_front_and_keeps_it_non_dominated(zdt_run):
    opt, _, (state, sizes) = zdt_run
    x, f, v, valid = (np.asarray(a) for a in opt.front(state))
    assert valid.sum() == sizes[-1] >= 10
    f = f[valid]
    g = 1.0 + 9.0 * np.mean(x[valid][:, 1:], axis=1)
    assert np.median(g) < 1.5  # the front of ZDT1 is g = 1; a random point has g ~ 5.5
    for i in range(len(f)):
        for j in range(len(f)):
            assert not reference_dominates(f[j], 0.0, f[i], 0.0)
    np.testing.assert_allclose(np.asarray(zdt1(jnp.asarray(x[valid]))[0]), f, rtol=1e-14)


def test_the_same_key_gives_the_same_front_and_chunks_equal_one_run(zdt_run):
    opt, run, (state, _) = zdt_run
    again, _ = run(jax.random.PRNGKey(0))
    chunked = jax.jit(lambda key, s, n: opt.run(key, zdt1, n, s), static_argnums=2)
    start = jax.jit(opt.init)(jax.random.split(jax.random.PRNGKey(0))[0])
    first, _ = chunked(jax.random.PRNGKey(0), start, 10)
    second, _ = chunked(jax.random.PRNGKey(0), first, 20)
    for a, b, c in zip(state, again, second, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_allclose(a, c, rtol=1e-12)


def test_a_failed_evaluation_never_enters_the_archive():
    opt = MOPSO(num_particles=4, num_iterations=3, bounds=Bounds(np.zeros(1), np.ones(1)))
    state = jax.jit(opt.init)(jax.random.PRNGKey(1))
    objectives = jnp.asarray([[1.0, jnp.nan], [2.0, 1.0], [jnp.inf, 0.0], [1.0, 2.0]])
    state = jax.jit(opt.tell)(jax.random.PRNGKey(2), state, objectives)
    kept = np.asarray(state.archive_objectives)[np.asarray(state.archive_valid)]
    assert sorted(map(tuple, kept)) == [(1.0, 2.0), (2.0, 1.0)]
    assert np.all(np.isinf(np.asarray(state.objectives)[[0, 2]]))


def test_bad_settings_and_shapes_are_one_line():
    bounds = Bounds(np.zeros(1), np.ones(1))
    for bad in (dict(num_particles=0), dict(archive_size=0), dict(mutation_rate=-1.0),
                dict(boundary="wrap"), dict(velocity_limit=0.0)):  # fmt: skip
        with pytest.raises(ConfigError):
            MOPSO(**{"num_particles": 2, "num_iterations": 2, "bounds": bounds, **bad})
    opt = MOPSO(num_particles=2, num_iterations=2, bounds=bounds)
    with pytest.raises(ConfigError, match="shape"):
        opt.tell(jax.random.PRNGKey(0), opt.init(jax.random.PRNGKey(0)), jnp.zeros((2, 3)))
