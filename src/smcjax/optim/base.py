"""Shared machinery of the swarm optimisers.

Holds the optimiser state (:class:`SwarmState`) and its (de)serialisation, the boundary
handling, the NaN rule for fitness values and :class:`SwarmOptimiser`, which implements
``init``/``ask``/``tell``/``run`` once for both :class:`~smcjax.optim.PSO` and
:class:`~smcjax.optim.MPSO`. The two subclasses differ only in their coefficient schedule
(:meth:`SwarmOptimiser.coefficients`) and in the default of ``random_factors``.

Coordinates
-----------
The swarm moves in the *search coordinates* of its :class:`~smcjax.optim.Bounds`
(``smcjax.optim.bounds``): ``log10(x)`` for the dimensions flagged in ``Bounds.log_scale`` and
``x`` itself for the others. Positions, velocities, personal bests and the velocity limit
live in search coordinates; :meth:`SwarmOptimiser.ask` and
``SwarmState.best_position`` are in the real gain space.
"""

import abc
from collections.abc import Callable, Mapping
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._spec.errors import ConfigError
from .bounds import Bounds

BOUNDARY_MODES = ("clip", "reflect")


class SwarmState(NamedTuple):
    """State of a swarm optimiser: arrays only, so it can be jitted, vmapped and saved.

    ``P`` is the number of particles and ``D`` the number of dimensions.

    Attributes
    ----------
    position : (P, D) float
        Current positions, search coordinates; :meth:`SwarmOptimiser.ask` returns them in
        the real space for evaluation.
    velocity : (P, D) float
        Current velocities, search coordinates.
    fitness : (P,) float
        Fitness of the positions evaluated at the last ``tell`` (after the NaN rule); ``+inf``
        before the first.
    personal_best_position : (P, D) float
        Best position seen by each particle, search coordinates.
    personal_best_fitness : (P,) float
        Fitness at ``personal_best_position``; ``+inf`` while a particle has none.
    best_position : (D,) float
        Global best over all particles and iterations, **real** space.
    best_fitness : () float
        Fitness at ``best_position``; ``+inf`` until a finite fitness has been seen.
    subswarm : (P,) int32
        Subswarm index of each particle, in ``0 .. num_subswarms - 1``.
    iteration : () int32
        Number of ``tell`` calls so far; the 0-based iteration number ``i`` of the schedules.
    """

    position: jax.Array
    velocity: jax.Array
    fitness: jax.Array
    personal_best_position: jax.Array
    personal_best_fitness: jax.Array
    best_position: jax.Array
    best_fitness: jax.Array
    subswarm: jax.Array
    iteration: jax.Array


def state_to_dict(state: SwarmState) -> dict[str, np.ndarray]:
    """Copy a state into a dict of NumPy arrays, e.g. for ``numpy.savez(path, **d)``."""
    return {name: np.asarray(value) for name, value in state._asdict().items()}


def state_from_dict(arrays: Mapping[str, ArrayLike]) -> SwarmState:
    """Rebuild a state from :func:`state_to_dict` output (or the ``numpy.load`` of it).

    Values and dtypes are restored exactly, so a resumed run equals an uninterrupted one.

    Raises
    ------
    ConfigError
        If a field is missing or an unknown one is present.
    """
    names = set(arrays.keys())
    expected = set(SwarmState._fields)
    if names != expected:
        raise ConfigError(
            f"swarm state: missing fields {sorted(expected - names)}, "
            f"unknown fields {sorted(names - expected)}"
        )
    return SwarmState(**{name: jnp.asarray(np.asarray(arrays[name])) for name in expected})


def sanitise_fitness(fitness: ArrayLike) -> jax.Array:
    """Map NaN and +-inf fitness values to ``+inf`` (worst for minimisation).

    A failed evaluation then never becomes a personal or global best and never stops a run.
    """
    fitness = jnp.asarray(fitness)
    return jnp.where(jnp.isfinite(fitness), fitness, jnp.inf)


def apply_boundary(
    position: jax.Array,
    velocity: jax.Array,
    lower: jax.Array,
    upper: jax.Array,
    mode: str,
) -> tuple[jax.Array, jax.Array]:
    """Bring moved particles back into ``[lower, upper]``, per component.

    Parameters
    ----------
    position : (..., D) array
        Positions after the move ``X + V``, possibly outside the box.
    velocity : (..., D) array
        The velocities of that move.
    lower, upper : (D,) array
        The box, same coordinates as ``position``.
    mode : {"clip", "reflect"}
        ``"clip"``: an outside component is set to the nearest limit and its velocity component
        to zero. ``"reflect"``: an outside component is mirrored at the violated limit, as often
        as needed (the position is folded with period ``2 (upper - lower)``), and its velocity
        component is negated once per mirroring, i.e. negated if the count is odd.

    Returns
    -------
    position, velocity : arrays
        Positions inside ``[lower, upper]`` (guaranteed: a final clip absorbs rounding; inside
        components are returned unchanged) and the corresponding velocities.
    """
    outside = (position < lower) | (position > upper)
    if mode == "clip":
        return jnp.clip(position, lower, upper), jnp.where(outside, 0.0, velocity)
    if mode == "reflect":
        width = upper - lower
        folded = jnp.mod(position - lower, 2.0 * width)  # in [0, 2 width)
        mirrored = outside & (folded > width)  # an odd number of reflections
        reflected = lower + jnp.where(mirrored, 2.0 * width - folded, folded)
        # Inside components are left exactly as they are.
        position = jnp.where(outside, jnp.clip(reflected, lower, upper), position)
        return position, jnp.where(mirrored, -velocity, velocity)
    raise ConfigError(f"boundary: unknown mode {mode!r}, choose one of {BOUNDARY_MODES}")


class SwarmOptimiser(eqx.Module):
    """Particle swarm with subswarms, velocity limit and boundary handling (minimisation).

    One iteration (``tell``), with ``i = state.iteration`` counted from 0:

    1. Fitness values go through :func:`sanitise_fitness` (NaN, +-inf -> +inf).
    2. Personal bests are replaced where the new fitness is strictly lower; the global best is
       the best personal best over all particles (ties: lowest particle index).
    3. Regrouping (DMS-PSO, Liang and Suganthan 2005): when ``i > 0`` and
       ``i % regroup_every == 0``, a random permutation of the particle indices is drawn from
       the key (the ``argsort`` of ``P`` uniform draws) and cut into ``num_subswarms``
       contiguous blocks of equal size; block ``s`` is subswarm ``s``. ``init`` draws the
       first grouping the same way.
    4. The social attractor of each particle is the best personal best of its subswarm (lbest;
       ties: lowest particle index). ``num_subswarms=1`` makes it the global best (gbest).
    5. Velocity update with ``(w, c1, c2) = coefficients(min(i, num_iterations))``::

           V <- w V + c1 r1 (P_i - X_i) + c2 r2 (L_i - X_i)

       (2.31) / (2.33), where ``r1, r2`` are uniform in [0, 1), drawn per particle and
       dimension, if ``random_factors`` and 1 otherwise; then each component is clipped to
       ``+-velocity_limit * (search_upper - search_lower)``.
    6. Position update ``X <- X + V`` (2.32), then :func:`apply_boundary`.

    Parameters
    ----------
    num_particles : int
        Swarm size ``P``; a multiple of ``num_subswarms``.
    num_iterations : int
        Iteration horizon ``k_max`` of the coefficient schedule and default length of
        :meth:`run`. Past it the schedule is held at its value for ``i = k_max``.
    bounds : Bounds
        Search box.
    num_subswarms : int
        Number of equal subswarms (1: a single gbest swarm).
    regroup_every : int
        Regrouping period in iterations.
    velocity_limit : float
        Velocity limit as a fraction of each dimension's range in search coordinates.
    boundary : {"clip", "reflect"}
        Boundary handling, see :func:`apply_boundary`.
    random_factors : bool
        Multiply the cognitive and social terms by uniform random factors ``r1, r2``.
    """

    num_particles: int = eqx.field(static=True)
    # Data, not structure: a jitted function taking the optimiser as an argument serves any
    # horizon of the coefficient schedule with one compiled program (pass ``run`` a length).
    num_iterations: int
    bounds: Bounds
    num_subswarms: int = eqx.field(static=True, default=1)
    regroup_every: int = eqx.field(static=True, default=10)
    velocity_limit: float = eqx.field(static=True, default=0.2)
    boundary: str = eqx.field(static=True, default="reflect")
    random_factors: bool = eqx.field(static=True, default=True)

    def __check_init__(self) -> None:
        if self.num_particles < 1 or self.num_subswarms < 1:
            raise ConfigError("swarm: num_particles and num_subswarms must be >= 1")
        if self.num_particles % self.num_subswarms != 0:
            raise ConfigError(
                f"swarm: num_particles ({self.num_particles}) must be a multiple of "
                f"num_subswarms ({self.num_subswarms})"
            )
        if self.num_iterations < 1 or self.regroup_every < 1:
            raise ConfigError("swarm: num_iterations and regroup_every must be >= 1")
        if not (np.isfinite(self.velocity_limit) and self.velocity_limit > 0.0):
            raise ConfigError(
                f"swarm: velocity_limit must be finite and > 0, got {self.velocity_limit}"
            )
        if self.boundary not in BOUNDARY_MODES:
            raise ConfigError(
                f"swarm: unknown boundary {self.boundary!r}, choose one of {BOUNDARY_MODES}"
            )

    @abc.abstractmethod
    def coefficients(self, iteration: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Inertia ``w``, cognitive ``c1`` and social ``c2`` coefficients at ``iteration``."""

    @property
    def max_velocity(self) -> jax.Array:
        """Velocity limit per dimension in search coordinates, shape (D,)."""
        return self.velocity_limit * (self.bounds.search_upper - self.bounds.search_lower)

    def _uniform(self, key: jax.Array, num_columns: int, dtype: jnp.dtype) -> jax.Array:
        """Uniform [0, 1) draws, shape (P, num_columns), from one flat draw.

        A single flat draw compiles several times faster than one or more 2-D draws (the
        threefry kernel grows with the rank of the requested shape, also under ``vmap``).
        """
        flat = jax.random.uniform(key, (self.num_particles * num_columns,), dtype)
        return flat.reshape(self.num_particles, num_columns)

    def _group(self, sort_keys: jax.Array) -> jax.Array:
        """Subswarm index per particle from uniform ``sort_keys`` (P,).

        ``argsort(sort_keys)`` is a uniformly random permutation of the particle indices; it is
        cut into ``num_subswarms`` contiguous blocks of equal size, block ``s`` being subswarm
        ``s``.
        """
        permutation = jnp.argsort(sort_keys)
        block = jnp.arange(self.num_particles, dtype=jnp.int32) // (
            self.num_particles // self.num_subswarms
        )
        return jnp.zeros(self.num_particles, dtype=jnp.int32).at[permutation].set(block)

    def init(self, key: jax.Array) -> SwarmState:
        """Start a swarm.

        Positions are uniform in the box (search coordinates); velocities are uniform in
        ``+-max_velocity / 2``; the first grouping into subswarms is random. Nothing is
        evaluated yet: personal and global best fitness start at ``+inf``.
        """
        num_dims = self.bounds.num_dims
        dtype = self.bounds.lower.dtype
        uniform = self._uniform(key, 2 * num_dims + 1, dtype)
        lower, upper = self.bounds.search_lower, self.bounds.search_upper
        position = lower + (upper - lower) * uniform[:, :num_dims]
        velocity = 0.5 * self.max_velocity * (2.0 * uniform[:, num_dims:-1] - 1.0)
        no_fitness = jnp.full((self.num_particles,), jnp.inf, dtype=dtype)
        return SwarmState(
            position=position,
            velocity=velocity,
            fitness=no_fitness,
            personal_best_position=position,
            personal_best_fitness=no_fitness,
            best_position=self.bounds.to_real_space(position[0]),
            best_fitness=jnp.asarray(jnp.inf, dtype=dtype),
            subswarm=self._group(uniform[:, -1]),
            iteration=jnp.asarray(0, dtype=jnp.int32),
        )

    def ask(self, state: SwarmState) -> jax.Array:
        """Positions to evaluate, shape (P, D), in the real gain space."""
        return self.bounds.to_real_space(state.position)

    def tell(self, key: jax.Array, state: SwarmState, fitness: ArrayLike) -> SwarmState:
        """Take the fitness of ``ask(state)``, update the bests, regroup if due, and move.

        Parameters
        ----------
        key : PRNG key
            Fresh key for this iteration; it draws the regrouping and ``r1, r2``.
        state : SwarmState
            The state whose positions were evaluated.
        fitness : (P,) array
            Fitness of ``ask(state)``, lower is better; NaN and +-inf count as ``+inf``.

        Returns
        -------
        SwarmState
            The moved swarm, ``iteration`` incremented by one.
        """
        fitness = jnp.asarray(fitness)
        if fitness.shape != (self.num_particles,):
            raise ConfigError(
                f"tell: fitness must have shape ({self.num_particles},), got {fitness.shape}"
            )
        fitness = sanitise_fitness(fitness).astype(state.personal_best_fitness.dtype)
        num_dims = self.bounds.num_dims
        # Columns: r1 (D) and r2 (D) if used, then the regrouping sort keys.
        num_columns = 2 * num_dims + 1 if self.random_factors else 1
        uniform = self._uniform(key, num_columns, state.position.dtype)

        improved = fitness < state.personal_best_fitness
        personal_best_position = jnp.where(
            improved[:, None], state.position, state.personal_best_position
        )
        personal_best_fitness = jnp.where(improved, fitness, state.personal_best_fitness)
        leader = jnp.argmin(personal_best_fitness)

        regroup = (state.iteration > 0) & (state.iteration % self.regroup_every == 0)
        subswarm = jnp.where(regroup, self._group(uniform[:, -1]), state.subswarm)
        social_attractor = self._subswarm_bests(
            personal_best_position, personal_best_fitness, subswarm
        )

        schedule_iteration = jnp.minimum(state.iteration, self.num_iterations)
        inertia, cognitive, social = self.coefficients(schedule_iteration)
        if self.random_factors:  # r1, r2 of (2.31)
            cognitive = cognitive * uniform[:, :num_dims]
            social = social * uniform[:, num_dims : 2 * num_dims]
        # Velocity update (2.31) / (2.33) with the subswarm best as the social attractor.
        velocity = (
            inertia * state.velocity
            + cognitive * (personal_best_position - state.position)
            + social * (social_attractor - state.position)
        )
        velocity = jnp.clip(velocity, -self.max_velocity, self.max_velocity)
        # Position update (2.32), kept inside the box.
        position, velocity = apply_boundary(
            state.position + velocity,
            velocity,
            self.bounds.search_lower,
            self.bounds.search_upper,
            self.boundary,
        )
        return SwarmState(
            position=position,
            velocity=velocity,
            fitness=fitness,
            personal_best_position=personal_best_position,
            personal_best_fitness=personal_best_fitness,
            best_position=self.bounds.to_real_space(personal_best_position[leader]),
            best_fitness=personal_best_fitness[leader],
            subswarm=subswarm,
            iteration=state.iteration + 1,
        )

    def _subswarm_bests(
        self, best_position: jax.Array, best_fitness: jax.Array, subswarm: jax.Array
    ) -> jax.Array:
        """Best personal best of each particle's subswarm, shape (P, D)."""
        member = subswarm[None, :] == jnp.arange(self.num_subswarms)[:, None]  # (S, P)
        subswarm_best_fitness = jnp.min(jnp.where(member, best_fitness, jnp.inf), axis=1)
        # First member attaining the minimum; one always does, even when it is +inf.
        is_leader = member & (best_fitness[None, :] == subswarm_best_fitness[:, None])
        leader = jnp.argmax(is_leader, axis=1)
        return best_position[leader][subswarm]

    def run(
        self,
        key: jax.Array,
        fitness_fn: Callable[[jax.Array], jax.Array],
        num_iterations: int | None = None,
        state: SwarmState | None = None,
    ) -> tuple[SwarmState, jax.Array]:
        """Iterate ask / evaluate / tell in a ``lax.scan``.

        Parameters
        ----------
        key : PRNG key
            Split into an initialisation key (used only when ``state`` is None) and an
            iteration key; iteration ``i`` uses ``fold_in(iteration_key, i)``. Passing the same
            key to successive calls that continue a state therefore gives exactly the run of a
            single call: chunked runs and runs resumed from a saved state are bit-identical,
            provided every piece (including an ``init`` done outside ``run``) is jitted: eager
            calls may round differently in the last bit, as XLA fuses operations under
            ``jit``.
        fitness_fn : callable
            Maps positions (P, D) in the real space to fitness (P,), lower is better.
        num_iterations : int, optional
            Number of iterations of this call; default ``self.num_iterations``.
        state : SwarmState, optional
            State to continue; default a fresh ``init``.

        Returns
        -------
        state : SwarmState
            Final state.
        best_history : (num_iterations,) array
            ``best_fitness`` after each iteration.
        """
        key_init, key_iterations = jax.random.split(key)
        if state is None:
            state = self.init(key_init)

        def iterate(state: SwarmState, _: None) -> tuple[SwarmState, jax.Array]:
            key_iteration = jax.random.fold_in(key_iterations, state.iteration)
            state = self.tell(key_iteration, state, fitness_fn(self.ask(state)))
            return state, state.best_fitness

        length = self.num_iterations if num_iterations is None else num_iterations
        return jax.lax.scan(iterate, state, length=length)
