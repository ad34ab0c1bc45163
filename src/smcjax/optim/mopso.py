"""Multi-objective particle swarm (MOPSO) with an external archive and crowding distance.

The swarm of :class:`MOPSO` minimises two or three objectives at once. It keeps

* an **external archive** of at most ``archive_size`` mutually non-dominated positions: after
  every evaluation the archive and the swarm are pooled, the non-dominated members of the pool
  are kept, and when there are more than ``archive_size`` the most crowded are dropped
  (smallest crowding distance, Deb et al. 2002, one truncation per iteration as MOPSO-CD of
  Raquel and Naval 2005 does);
* a **personal best** per particle, replaced by a new position that dominates it, kept if it
  dominates the new one, and replaced with probability 1/2 if neither dominates (Coello
  Coello, Pulido and Lechuga 2004);
* a **leader** per particle, drawn from the archive by a binary tournament on the crowding
  distance (the less crowded of two uniformly drawn members), so the swarm spreads along the
  front instead of piling onto one part of it.

The move is the PSO update (2.31)-(2.32) with the leader in place of the global best, the
velocity limit and the boundary handling of :class:`~smcjax.optim.base.SwarmOptimiser`, then
Coello's mutation: with probability ``p = (1 - i / k_max)^(5 / mutation_rate)`` a particle
has one uniformly chosen dimension redrawn uniformly within ``+-p`` of the box's width of its
value (a wide search early that fades to none).

Constrained domination
    With ``[tuning] constraints`` every evaluation has a total normalised violation ``V``
    (``smcjax._tuning.constraints``). ``a`` dominates ``b`` when ``a`` is feasible and ``b``
    not, when both are infeasible and ``V_a < V_b``, or when both are feasible and ``a`` is no
    worse in every objective and better in one (Deb 2000; docs/derivations.md, "Pareto
    fronts"). Without constraints ``V = 0`` everywhere and this is plain Pareto domination.
    An evaluation with a NaN or infinite objective counts as +inf in every objective and in
    ``V``: it is dominated by everything else and never enters the archive.

Everything is a pure function of a :class:`MOPSOState` (arrays only) and explicit PRNG keys,
in the search coordinates of the :class:`~smcjax.optim.Bounds`, as for the single-objective
swarms (``smcjax.optim.base``).
"""

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._spec.errors import ConfigError
from .base import BOUNDARY_MODES, apply_boundary
from .bounds import Bounds


class MOPSOState(NamedTuple):
    """State of :class:`MOPSO`: arrays only (jit, vmap, save).

    ``P`` particles, ``D`` dimensions, ``M`` objectives, ``A`` the archive's capacity.
    Positions are in search coordinates; :meth:`MOPSO.ask` and :meth:`MOPSO.front` give the
    real gain space.

    Attributes
    ----------
    position, velocity : (P, D) float
    objectives : (P, M) float
        The objectives of the last evaluated positions (after :func:`sanitise_objectives`).
    violation : (P,) float
        Their total constraint violations (0: feasible).
    personal_best_position : (P, D) float
    personal_best_objectives : (P, M) float
    personal_best_violation : (P,) float
    archive_position : (A, D) float
        The archive, its members first: ``archive_valid`` is True on ``[0, n)`` only.
    archive_objectives : (A, M) float
        +inf on the empty slots.
    archive_violation : (A,) float
    archive_valid : (A,) bool
    iteration : () int32
        Number of ``tell`` calls so far.
    """

    position: jax.Array
    velocity: jax.Array
    objectives: jax.Array
    violation: jax.Array
    personal_best_position: jax.Array
    personal_best_objectives: jax.Array
    personal_best_violation: jax.Array
    archive_position: jax.Array
    archive_objectives: jax.Array
    archive_violation: jax.Array
    archive_valid: jax.Array
    iteration: jax.Array


def sanitise_objectives(objectives: ArrayLike, violation: ArrayLike) -> tuple:
    """``(objectives, violation)`` with every row that has a NaN or infinite objective (or a
    NaN violation) set to +inf throughout: a failed evaluation is the worst of all."""
    objectives = jnp.asarray(objectives)
    violation = jnp.asarray(violation, dtype=objectives.dtype)
    failed = ~jnp.all(jnp.isfinite(objectives), axis=-1) | jnp.isnan(violation)
    return (
        jnp.where(failed[..., None], jnp.inf, objectives),
        jnp.where(failed, jnp.inf, violation),
    )


def dominates(fa, va, fb, vb) -> jax.Array:
    """Constrained domination (module docstring): does ``(fa, va)`` dominate ``(fb, vb)``?

    ``fa``, ``fb`` are (..., M) objectives and ``va``, ``vb`` (...) total violations
    (broadcast against each other).
    """
    feasible_a, feasible_b = va <= 0.0, vb <= 0.0
    pareto = jnp.all(fa <= fb, axis=-1) & jnp.any(fa < fb, axis=-1)
    both_infeasible = ~feasible_a & ~feasible_b
    return (
        (feasible_a & ~feasible_b)
        | (both_infeasible & (va < vb))
        | (feasible_a & feasible_b & pareto)
    )


def non_dominated(objectives, violation, valid) -> jax.Array:
    """(N,) mask of the members of the set ``valid`` that no other valid member dominates,
    with one member per distinct ``(objectives, violation)`` (the lowest index) and none with a
    non-finite objective."""
    f, v = objectives, violation
    n = f.shape[0]
    dominated_by = dominates(f[:, None, :], v[:, None], f[None, :, :], v[None, :])  # [i, j]
    dominated_by = dominated_by & valid[:, None]
    dominated = jnp.any(dominated_by, axis=0)
    same = jnp.all(f[:, None, :] == f[None, :, :], axis=-1) & (v[:, None] == v[None, :])
    earlier = jnp.arange(n)[:, None] < jnp.arange(n)[None, :]
    duplicate = jnp.any(same & earlier & valid[:, None], axis=0)
    finite = jnp.all(jnp.isfinite(f), axis=-1) & jnp.isfinite(v)
    return valid & finite & ~dominated & ~duplicate


def crowding_distance(objectives, mask) -> jax.Array:
    """(N,) crowding distance of the members of ``mask`` (0 outside it).

    Per objective the members are sorted; the two extremes get +inf and each other member the
    gap between its neighbours divided by the objective's range over the members, summed
    over the objectives (Deb et al. 2002, docs/derivations.md "Pareto fronts"). An objective
    with no range over the members adds nothing.
    """
    n, m = objectives.shape
    count = jnp.sum(mask)
    distance = jnp.zeros(n, dtype=objectives.dtype)
    for k in range(m):
        f = jnp.where(mask, objectives[:, k], jnp.inf)
        order = jnp.argsort(f, stable=True)  # members first, ascending
        ranked = f[order]
        rank = jnp.arange(n)
        low, high = ranked[0], ranked[jnp.maximum(count - 1, 0)]
        span = high - low
        previous = jnp.concatenate([ranked[:1], ranked[:-1]])
        following = jnp.concatenate([ranked[1:], ranked[-1:]])
        gap = jnp.where(span > 0.0, (following - previous) / jnp.where(span > 0.0, span, 1.0), 0.0)
        extreme = (rank == 0) | (rank == count - 1)
        share = jnp.where(extreme, jnp.inf, gap)
        share = jnp.where(rank < count, share, 0.0)
        distance = distance + jnp.zeros(n, dtype=objectives.dtype).at[order].set(share)
    return jnp.where(mask, distance, 0.0)


def update_archive(archive, candidates, size: int) -> tuple:
    """The archive after pooling it with ``candidates``.

    ``archive`` and ``candidates`` are ``(position, objectives, violation, valid)`` tuples; the
    result, of ``size`` slots, holds the non-dominated members of the pool, at most ``size`` of
    them: the least crowded (largest crowding distance, ties to the lower pool index) when
    there are more. Members come first, in that order.
    """
    position, objectives, violation, valid = (
        jnp.concatenate([a, c]) for a, c in zip(archive, candidates, strict=True)
    )
    keep = non_dominated(objectives, violation, valid)
    crowding = crowding_distance(objectives, keep)
    score = jnp.where(keep, crowding, -1.0)
    order = jnp.argsort(-score, stable=True)[:size]
    return (
        position[order],
        jnp.where(keep[order][:, None], objectives[order], jnp.inf),
        jnp.where(keep[order], violation[order], jnp.inf),
        keep[order],
    )


class MOPSO(eqx.Module):
    """Multi-objective PSO with an external archive and crowding distance (minimisation).

    Parameters
    ----------
    num_particles : int
        Swarm size ``P``.
    num_iterations : int
        ``k_max`` of the mutation schedule and default length of :meth:`run`.
    bounds : Bounds
        Search box.
    num_objectives : int
        ``M``, 2 or 3 for the command line (any ``M >= 1`` works here).
    archive_size : int
        Capacity ``A`` of the external archive: the most points the front can have.
    inertia, cognitive, social : float
        ``w``, ``c1``, ``c2`` of the velocity update (MOPSO-CD's 0.4, 1, 1 by default).
    mutation_rate : float
        Coello's mutation rate ``mr`` (0 switches the mutation off).
    velocity_limit : float
        Velocity limit as a fraction of each dimension's range in search coordinates.
    boundary : {"clip", "reflect"}
        See :func:`~smcjax.optim.base.apply_boundary`.
    """

    num_particles: int = eqx.field(static=True)
    num_iterations: int
    bounds: Bounds
    num_objectives: int = eqx.field(static=True, default=2)
    archive_size: int = eqx.field(static=True, default=100)
    inertia: float = eqx.field(static=True, default=0.4)
    cognitive: float = eqx.field(static=True, default=1.0)
    social: float = eqx.field(static=True, default=1.0)
    mutation_rate: float = eqx.field(static=True, default=0.5)
    velocity_limit: float = eqx.field(static=True, default=0.2)
    boundary: str = eqx.field(static=True, default="reflect")

    def __check_init__(self) -> None:
        if self.num_particles < 1 or self.archive_size < 1 or self.num_objectives < 1:
            raise ConfigError("MOPSO: num_particles, archive_size and num_objectives must be >= 1")
        if self.num_iterations < 1:
            raise ConfigError("MOPSO: num_iterations must be >= 1")
        values = (self.inertia, self.cognitive, self.social, self.mutation_rate)
        if not all(np.isfinite(value) for value in values) or self.mutation_rate < 0.0:
            raise ConfigError("MOPSO: the coefficients must be finite, mutation_rate >= 0")
        if not (np.isfinite(self.velocity_limit) and self.velocity_limit > 0.0):
            raise ConfigError(
                f"MOPSO: velocity_limit must be finite and > 0, got {self.velocity_limit}"
            )
        if self.boundary not in BOUNDARY_MODES:
            raise ConfigError(
                f"MOPSO: unknown boundary {self.boundary!r}, choose one of {BOUNDARY_MODES}"
            )

    @property
    def max_velocity(self) -> jax.Array:
        """Velocity limit per dimension in search coordinates, shape (D,)."""
        return self.velocity_limit * (self.bounds.search_upper - self.bounds.search_lower)

    def _uniform(self, key: jax.Array, num_columns: int, dtype) -> jax.Array:
        # One flat draw (see SwarmOptimiser._uniform: it compiles faster than a 2-D one).
        flat = jax.random.uniform(key, (self.num_particles * num_columns,), dtype)
        return flat.reshape(self.num_particles, num_columns)

    def init(self, key: jax.Array) -> MOPSOState:
        """Positions uniform in the box, velocities uniform in ``+-max_velocity / 2``, nothing
        evaluated (every objective +inf) and an empty archive."""
        d, m, a = self.bounds.num_dims, self.num_objectives, self.archive_size
        dtype = self.bounds.lower.dtype
        uniform = self._uniform(key, 2 * d, dtype)
        lower, upper = self.bounds.search_lower, self.bounds.search_upper
        position = lower + (upper - lower) * uniform[:, :d]
        velocity = 0.5 * self.max_velocity * (2.0 * uniform[:, d:] - 1.0)
        none = jnp.full((self.num_particles, m), jnp.inf, dtype=dtype)
        no_violation = jnp.full((self.num_particles,), jnp.inf, dtype=dtype)
        return MOPSOState(
            position=position,
            velocity=velocity,
            objectives=none,
            violation=no_violation,
            personal_best_position=position,
            personal_best_objectives=none,
            personal_best_violation=no_violation,
            archive_position=jnp.zeros((a, d), dtype=dtype) + lower,
            archive_objectives=jnp.full((a, m), jnp.inf, dtype=dtype),
            archive_violation=jnp.full((a,), jnp.inf, dtype=dtype),
            archive_valid=jnp.zeros((a,), dtype=bool),
            iteration=jnp.asarray(0, dtype=jnp.int32),
        )

    def ask(self, state: MOPSOState) -> jax.Array:
        """Positions to evaluate, shape (P, D), in the real gain space."""
        return self.bounds.to_real_space(state.position)

    def tell(
        self,
        key: jax.Array,
        state: MOPSOState,
        objectives: ArrayLike,
        violation: ArrayLike | None = None,
    ) -> MOPSOState:
        """Take the objectives (and violations) of ``ask(state)``, update the archive and the
        personal bests, and move.

        Parameters
        ----------
        key : PRNG key
            Fresh key for this iteration (the coins, tournaments, r1, r2 and the mutation).
        state : MOPSOState
        objectives : (P, M) array
            Lower is better; a row with a NaN or infinite entry counts as +inf throughout.
        violation : (P,) array, optional
            Total normalised constraint violation (default 0: unconstrained).
        """
        p, d, m = self.num_particles, self.bounds.num_dims, self.num_objectives
        objectives = jnp.asarray(objectives)
        if objectives.shape != (p, m):
            raise ConfigError(
                f"tell: objectives must have shape ({p}, {m}), got {objectives.shape}"
            )
        dtype = state.position.dtype
        violation = jnp.zeros(p, dtype=dtype) if violation is None else jnp.asarray(violation)
        objectives, violation = sanitise_objectives(objectives.astype(dtype), violation)
        # Columns: r1 (D), r2 (D), two tournament draws, the personal-best coin, the mutation's
        # coin, dimension and value.
        uniform = self._uniform(key, 2 * d + 6, dtype)
        r1, r2 = uniform[:, :d], uniform[:, d : 2 * d]
        pick_a, pick_b, coin, mutate_coin, mutate_dim, mutate_value = (
            uniform[:, 2 * d + j] for j in range(6)
        )

        # The archive pooled with the evaluated swarm.
        archive = update_archive(
            (
                state.archive_position,
                state.archive_objectives,
                state.archive_violation,
                state.archive_valid,
            ),
            (state.position, objectives, violation, jnp.ones(p, dtype=bool)),
            self.archive_size,
        )
        archive_position, archive_objectives, archive_violation, archive_valid = archive

        # Personal bests (Coello et al. 2004): dominance, a coin when neither dominates.
        new_wins = dominates(
            objectives, violation, state.personal_best_objectives, state.personal_best_violation
        )
        old_wins = dominates(
            state.personal_best_objectives, state.personal_best_violation, objectives, violation
        )
        replace = new_wins | (~old_wins & (coin < 0.5))
        personal_best_position = jnp.where(
            replace[:, None], state.position, state.personal_best_position
        )
        personal_best_objectives = jnp.where(
            replace[:, None], objectives, state.personal_best_objectives
        )
        personal_best_violation = jnp.where(replace, violation, state.personal_best_violation)

        # Leaders: a binary tournament on the crowding distance among the archive's members
        # (which come first); a particle's own best while the archive is empty.
        members = jnp.sum(archive_valid)
        crowding = crowding_distance(archive_objectives, archive_valid)
        top = jnp.maximum(members, 1)
        a = jnp.minimum((pick_a * top).astype(jnp.int32), top - 1)
        b = jnp.minimum((pick_b * top).astype(jnp.int32), top - 1)
        winner = jnp.where(crowding[b] > crowding[a], b, a)
        leader = jnp.where(members > 0, archive_position[winner], personal_best_position)

        velocity = (
            self.inertia * state.velocity
            + self.cognitive * r1 * (personal_best_position - state.position)
            + self.social * r2 * (leader - state.position)
        )
        velocity = jnp.clip(velocity, -self.max_velocity, self.max_velocity)
        lower, upper = self.bounds.search_lower, self.bounds.search_upper
        position, velocity = apply_boundary(
            state.position + velocity, velocity, lower, upper, self.boundary
        )

        # Coello's mutation, fading with the iterations.
        fraction = jnp.minimum(state.iteration.astype(dtype) / self.num_iterations, 1.0)
        if self.mutation_rate > 0.0:
            chance = (1.0 - fraction) ** (5.0 / self.mutation_rate)
        else:
            chance = jnp.zeros((), dtype=dtype)
        dim = jnp.minimum((mutate_dim * d).astype(jnp.int32), d - 1)
        chosen = (jnp.arange(d)[None, :] == dim[:, None]) & (mutate_coin < chance)[:, None]
        reach = chance * (upper - lower)
        redrawn = jnp.clip(position + (2.0 * mutate_value[:, None] - 1.0) * reach, lower, upper)
        position = jnp.where(chosen, redrawn, position)

        return MOPSOState(
            position=position,
            velocity=velocity,
            objectives=objectives,
            violation=violation,
            personal_best_position=personal_best_position,
            personal_best_objectives=personal_best_objectives,
            personal_best_violation=personal_best_violation,
            archive_position=archive_position,
            archive_objectives=archive_objectives,
            archive_violation=archive_violation,
            archive_valid=archive_valid,
            iteration=state.iteration + 1,
        )

    def front(self, state: MOPSOState) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """``(positions (A, D) real space, objectives (A, M), violation (A,), valid (A,))``:
        the archive (its members where ``valid``)."""
        return (
            self.bounds.to_real_space(state.archive_position),
            state.archive_objectives,
            state.archive_violation,
            state.archive_valid,
        )

    def run(
        self,
        key: jax.Array,
        objectives_fn: Callable[[jax.Array], tuple[jax.Array, jax.Array]],
        num_iterations: int | None = None,
        state: MOPSOState | None = None,
    ) -> tuple[MOPSOState, jax.Array]:
        """Iterate ask / evaluate / tell in a ``lax.scan``.

        ``key`` splits into an init key and an iteration key, iteration ``i`` using
        ``fold_in(iteration_key, i)`` (as :meth:`SwarmOptimiser.run`: chunked runs equal one
        long run). ``objectives_fn`` maps (P, D) real positions to ``(objectives (P, M),
        violation (P,))``. Returns the final state and the archive's size after each
        iteration.
        """
        key_init, key_iterations = jax.random.split(key)
        if state is None:
            state = self.init(key_init)

        def iterate(state: MOPSOState, _: None) -> tuple[MOPSOState, jax.Array]:
            key_iteration = jax.random.fold_in(key_iterations, state.iteration)
            values, violation = objectives_fn(self.ask(state))
            state = self.tell(key_iteration, state, values, violation)
            return state, jnp.sum(state.archive_valid)

        length = self.num_iterations if num_iterations is None else num_iterations
        return jax.lax.scan(iterate, state, length=length)
