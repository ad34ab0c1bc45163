"""Tuning objectives and the batched swarm cost: the tuner's hot path.

Compile once
    A cost is a pytree (:class:`ScenarioCost`, an ``eqx.Module``), not a closure: the plant
    parameters, x0 and the objective's weights are its leaves (data), while the closed loop
    (plant, controller, reference, disturbance and their settings), the untuned gains, the
    tuned gains' names, the objective and the simulation settings are static (structure).
    Module-level jitted functions that take it as an argument (:func:`swarm_cost` here,
    ``smcjax.tune``'s chunks) therefore compile once per structure and process: another seed,
    other tuned gains, bounds or plant parameter values reuse the compiled program. The
    closed loop's own numbers stay constants on purpose: XLA folds them (a constant exponent
    ``|s|^alpha`` becomes a square root, a constant ``1/phi`` a product), and the same
    Van der Pol swarm ran 5x slower with them as data (measured, docs/scaling.md).
"""

import abc
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._sim.build import build_closed_loop
from .._sim.sensor import noise_key, with_key, without_key
from .._sim.simulate import SimulationConfig, rollout
from .._spec.errors import ConfigError
from .._spec.schema import OBJECTIVES as OBJECTIVES
from .._spec.schema import WEIGHTED_TERMS as WEIGHTED_TERMS
from .._spec.schema import constraint_report
from .constraints import rank_key, violations


def check_objective(name: str) -> str:
    if name not in OBJECTIVES:
        raise ConfigError(f"unknown objective {name!r}; valid: {', '.join(OBJECTIVES)}")
    return name


def objective_value(metrics: dict, objective: str = "ise", weights: dict | None = None, t1=None):
    """The scalar cost of one rollout; +inf for a diverged or NaN rollout.

    A rollout that never reaches the boundary layer is charged the whole horizon as its
    reaching time.
    """
    cost = metrics[objective]
    for name, weight in (weights or {}).items():
        value = metrics[name]
        if name == "reaching_time":
            value = jnp.where(jnp.isnan(value), t1, value)
        cost = cost + weight * value
    return jnp.where(metrics["diverged"] | ~jnp.isfinite(cost), jnp.inf, cost)


def noise_keys(scenario):
    """The keys of the noise realisations a cost averages over ((noise_seeds, 2): realisations
    0 .. noise_seeds - 1 of ``[sensor] seed``), or None for a scenario without sensor noise.
    The same realisations for every particle (common random numbers): particles' costs
    compare."""
    sensor = scenario.sensor
    if sensor is None or not any(v > 0 for v in sensor.noise.values()):
        return None
    return jnp.stack([noise_key(sensor.seed, i) for i in range(sensor.noise_seeds)])


def mean_over_noise(cost_of, system, keys):
    """``cost_of(system)`` averaged over the noise realisations ``keys`` (None: one run of
    ``system`` as it is); +inf if any realisation diverges."""
    if keys is None:
        return cost_of(system)
    return jnp.mean(jax.vmap(lambda key: cost_of(with_key(system, key)))(keys))


def worst_over_noise(measure_of, system, keys):
    """``measure_of(system) -> (cost, values, violations)`` over the noise realisations ``keys``:
    the mean cost (as :func:`mean_over_noise`) and the worst value and violation of each
    constraint (a constraint holds in every realisation tuned on)."""
    if keys is None:
        return measure_of(system)
    cost, values, amounts = jax.vmap(lambda key: measure_of(with_key(system, key)))(keys)
    return jnp.mean(cost), jnp.max(values, axis=0), jnp.max(amounts, axis=0)


def constraint_limits(tuning) -> tuple[tuple, jax.Array | None]:
    """``(names, bounds)`` of ``[tuning] constraints``: static names, the bounds as data (None
    without constraints)."""
    names = tuple(tuning.constraints)
    if not names:
        return (), None
    return names, jnp.asarray([tuning.constraints[n] for n in names], dtype=float)


def gains_from_vector(vector, names: Sequence[str], fixed: dict) -> dict:
    """Gains dict with ``names`` taken from ``vector`` and the rest from ``fixed``."""
    gains = {name: jnp.asarray(value, dtype=float) for name, value in fixed.items()}
    for i, name in enumerate(names):
        gains[name] = vector[..., i]
    return gains


def untuned_gains(scenario, names: Sequence[str]) -> tuple:
    """The gains not in ``names``, as sorted ``(name, value)`` pairs: a cost's static part.

    The tuned gains come from the vector, so their start values are left out: a refinement
    from other start gains (or a tune of a scenario that differs only in them) reuses the
    compiled program.
    """
    return tuple(
        sorted((k, float(v)) for k, v in scenario.controller.gains.items() if k not in names)
    )


def as_data(tree):
    """``tree`` with its Python numbers as float64 arrays: traced values, never constants.

    A jitted function folds a closed-over number into its program and treats a Python number
    argument by its type (an int ``10`` and a float ``10.0`` compile apart); arrays are data.
    """
    return jax.tree.map(
        lambda leaf: (
            jnp.asarray(leaf, dtype=float)
            if isinstance(leaf, (int, float)) and not isinstance(leaf, bool)
            else leaf
        ),
        tree,
    )


class AbstractCost(eqx.Module):
    """A cost of gain vectors as a pytree: its arrays are data, its static fields structure.

    Compared and hashed by identity, so that ``jax.jit(cost)`` works: JAX keys its caches on
    the function, and the arrays are neither hashable nor comparable to a bool inside a
    trace. Programs are shared through the module-level jitted functions that take a cost as
    an argument (its tree structure is the cache key), not through ``jax.jit(cost)``.
    """

    def __hash__(self) -> int:
        return id(self)

    def __eq__(self, other) -> bool:
        return self is other

    @property
    @abc.abstractmethod
    def rollouts(self) -> int:
        """Rollouts per evaluation of one gain vector."""

    def measure(self, vector):
        """``(cost, values, violations)`` of a constrained cost (see :class:`ScenarioCost`)."""
        raise NotImplementedError(f"{type(self).__name__} measures no [tuning] constraints")

    @property
    def constrained(self) -> bool:
        """Whether the cost is the rank key of ``[tuning] constraints`` (it has ``measure``)."""
        return bool(getattr(self, "constraints", ()))


class ScenarioCost(AbstractCost):
    """The cost of one gain vector under one scenario: ``cost(vector, params=None)``.

    A pytree: :func:`make_cost` fills it from a scenario. Two scenarios of the same structure
    (plant, controller and signal kinds, tuned names, objective, weights' names, simulation
    settings) give costs of the same tree structure, which share compiled programs.
    """

    params: object
    x0: jax.Array
    weights: dict
    config: SimulationConfig
    system: object = eqx.field(static=True)
    fixed: tuple = eqx.field(static=True)
    names: tuple = eqx.field(static=True)
    objective: str = eqx.field(static=True)
    # The sensor's noise realisations (noise_keys), data; None without sensor noise.
    keys: jax.Array | None = None
    # [tuning] constraints: the metrics' names (structure) and bounds (data, None without).
    constraints: tuple = eqx.field(static=True, default=())
    limits: jax.Array | None = None

    @property
    def rollouts(self) -> int:
        """Rollouts per evaluation (one per noise realisation; a robust grid's cost has one
        per scenario)."""
        return 1 if self.keys is None else int(self.keys.shape[0])

    def __call__(self, vector, params=None):
        if self.constraints:  # Deb's rules as one fitness (smcjax._tuning.constraints)
            cost, _, amounts = self.measure(vector, params)
            return rank_key(cost, jnp.sum(amounts))
        params = self.params if params is None else params
        gains = gains_from_vector(vector, self.names, dict(self.fixed))

        def cost_of(system):
            sol = rollout(system, gains, params, self.x0, self.config, save_trace=False)
            return objective_value(sol.metrics, self.objective, self.weights, self.config.t1)

        return mean_over_noise(cost_of, self.system, self.keys)

    def measure(self, vector, params=None):
        """``(cost, values, violations)``: the objective (without the constraints) and the
        ``(C,)`` worst values and normalised violations of the constraints, from the same
        rollouts."""
        params = self.params if params is None else params
        gains = gains_from_vector(vector, self.names, dict(self.fixed))
        t1 = self.config.t1

        def measure_of(system):
            sol = rollout(system, gains, params, self.x0, self.config, save_trace=False)
            cost = objective_value(sol.metrics, self.objective, self.weights, t1)
            return (cost, *violations(sol.metrics, self.constraints, self.limits, t1))

        return worst_over_noise(measure_of, self.system, self.keys)


def make_cost(
    scenario,
    names: Sequence[str] | None = None,
    objective: str | None = None,
    *,
    nominal_model: bool = False,
):
    """The cost of one gain vector: ``f(vector, params) -> scalar`` (not jitted).

    ``names`` defaults to the scenario's tuned gains (its ``[tuning].bounds``), ``objective``
    to the scenario's objective. ``params`` defaults to the scenario's plant parameters, so
    the same function serves the robust grid (vmapped over parameters). The function is a
    :class:`ScenarioCost` pytree: pass it to a jitted function as an argument to reuse its
    compiled program across scenarios of the same structure. ``nominal_model``: the
    controller's model keeps the nominal parameters when ``params`` is another draw of the
    true plant (``build_closed_loop``), as on the robust grid.
    """
    system, params0, x0, config = build_closed_loop(scenario, nominal_model=nominal_model)
    tuning = scenario.tuning
    names = tuple(names if names is not None else tuning.names)
    constraints, limits = constraint_limits(tuning)
    return ScenarioCost(
        params=as_data(params0),
        x0=jnp.asarray(x0, dtype=float),
        system=without_key(system),
        keys=noise_keys(scenario),
        fixed=untuned_gains(scenario, names),
        weights=as_data(dict(tuning.weights)),
        config=config,
        names=names,
        objective=check_objective(objective or tuning.objective),
        constraints=constraints,
        limits=limits,
    )


class PenalisedCost(AbstractCost):
    """``J + weight sum_i v_i^2``: a constrained cost's smooth exterior penalty, whose gradient
    refinement follows (docs/derivations.md, "Constrained tuning"); ``weight = mu J_0``."""

    cost: AbstractCost
    weight: jax.Array

    @property
    def rollouts(self) -> int:
        return self.cost.rollouts

    def __call__(self, vector):
        cost, _, amounts = self.cost.measure(vector)
        return cost + self.weight * jnp.sum(amounts**2)


@jax.jit
def measure_cost(cost, vector):
    """``cost.measure(vector)`` jitted: a constrained cost's objective, constraint values and
    violations."""
    return cost.measure(vector)


def constrained_result(cost, vector, bounds: dict, t1: float) -> tuple[float, dict]:
    """``(objective, report)`` of a constrained cost at ``vector``: the objective without the
    constraints and :func:`smcjax._spec.schema.constraint_report` of their worst values."""
    value, values, _ = measure_cost(cost, jnp.asarray(vector, dtype=float))
    values = dict(zip(cost.constraints, map(float, values), strict=True))
    return float(value), constraint_report(values, bounds, t1)


@jax.jit
def evaluate_cost(cost, vector):
    """``cost(vector)``, jitted, with ``cost`` a pytree (compiled once per structure)."""
    return cost(vector)


@jax.jit
def _batched_cost(cost, vectors):
    return jax.vmap(cost)(vectors)


def swarm_cost(
    scenario, names: Sequence[str] | None = None, objective: str | None = None
) -> Callable[[jax.Array], jax.Array]:
    """One jitted call that evaluates a whole swarm: ``(P, D) gains -> (P,) costs``.

    ``jax.vmap`` over particles of the fixed-step rollout, no trajectories stored. The
    compiled program is shared by every ``swarm_cost`` of a scenario of the same structure
    and swarm size in the process.
    """
    cost = make_cost(scenario, names, objective)

    def evaluate(vectors):
        # An array made before smcjax enabled float64 would silently run in float32.
        if not (isinstance(vectors, jax.Array) and vectors.dtype == jnp.float64):
            vectors = jnp.asarray(vectors, dtype=jnp.float64)
        return _batched_cost(cost, vectors)

    return evaluate
