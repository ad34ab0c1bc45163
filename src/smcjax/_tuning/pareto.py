"""Multi-objective tuning: the Pareto front of two or three metrics (``[tuning] objectives``,
``smcjax tune --pareto``) with :class:`smcjax.optim.MOPSO`.

The swarm's evaluation is ``tune``'s: one ``jax.vmap`` over the particles of the fixed-step
rollout, inside the compiled ``lax.scan`` of ask / evaluate / tell (chunks of
``checkpoint_every`` iterations, the seed's keys as :func:`smcjax._tuning.tune.swarm_keys`),
the rollouts returning every objective at once (:class:`ObjectivesCost`). A diverged or NaN
rollout is +inf in every objective. With ``[tuning] constraints`` each rollout also gives its
total normalised violation (:func:`smcjax._tuning.constraints.violations`, the constrained
tune's code) and the swarm compares by constrained domination (``smcjax.optim.mopso``).

The front written is the final archive, each point re-evaluated by a single rollout (what
``smcjax simulate`` reports for its gains) and filtered once more for non-domination on those
values, sorted by the first objective. With ``robust`` each objective is instead the
``[robust]`` aggregate over the scenario's grid (:class:`GridObjectivesCost`), the grid's
rollouts inside the same vmapped call.
"""

import dataclasses
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._jax_setup import compile_events
from .._sim.build import build_closed_loop
from .._sim.sensor import with_key
from .._sim.simulate import rollout
from .._spec.errors import ConfigError
from .._spec.schema import PARETO_SCHEMA as PARETO_SCHEMA
from .._spec.schema import pareto_document, parse_objectives
from .._version import __version__
from ..optim import MOPSO
from .constraints import violations
from .cost import AbstractCost, ScenarioCost, gains_from_vector, make_cost
from .robust import GridCosts, aggregate_costs, grid_costs, robust_grid
from .sharding import resolve_devices
from .tune import CompiledChunks, search_bounds, swarm_search, tuned_gains

#: The archive's capacity by default: the most points a front can have.
ARCHIVE_SIZE = 100


def objective_vector(metrics: dict, objectives: tuple) -> jax.Array:
    """``(M,)`` objectives of one rollout, +inf in every one if the rollout diverged or any is
    NaN or infinite (a time that never occurred within the horizon)."""
    values = jnp.stack([jnp.asarray(metrics[name], dtype=float) for name in objectives])
    failed = metrics["diverged"] | ~jnp.all(jnp.isfinite(values))
    return jnp.where(failed, jnp.inf, values)


class ObjectivesCost(AbstractCost):
    """The objectives of one gain vector: ``cost(vector) -> (values (M,), violation ())``.

    A pytree over a :class:`~smcjax._tuning.cost.ScenarioCost` (its rollout, noise
    realisations and constraint bounds), so it compiles once per structure. Over several noise
    realisations each objective is their mean and the violation the sum of each constraint's
    worst (as the constrained single-objective cost).
    """

    base: ScenarioCost
    objectives: tuple = eqx.field(static=True)

    @property
    def rollouts(self) -> int:
        return self.base.rollouts

    def __call__(self, vector):
        base = self.base
        gains = gains_from_vector(vector, base.names, dict(base.fixed))
        t1 = base.config.t1

        def measure_of(system):
            sol = rollout(system, gains, base.params, base.x0, base.config, save_trace=False)
            _, amounts = violations(sol.metrics, base.constraints, base.limits, t1)
            return objective_vector(sol.metrics, self.objectives), amounts

        if base.keys is None:
            values, amounts = measure_of(base.system)
        else:
            values, amounts = jax.vmap(lambda key: measure_of(with_key(base.system, key)))(
                base.keys
            )
            values, amounts = jnp.mean(values, axis=0), jnp.max(amounts, axis=0)
        return values, jnp.sum(amounts)


def make_objectives_cost(scenario, objectives, names=None) -> ObjectivesCost:
    """The :class:`ObjectivesCost` of ``objectives`` on ``scenario`` (its tuned gains)."""
    return ObjectivesCost(
        base=make_cost(scenario, names), objectives=parse_objectives(list(objectives))
    )


class GridObjectivesCost(AbstractCost):
    """The ``[robust]`` aggregate of each objective over a robust grid:
    ``cost(vector) -> (values (M,), violation ())``.

    Every scenario of the grid (:class:`~smcjax._tuning.robust.GridCosts`, whose layout and
    evaluation it reuses) gives its objectives and violations; each objective is aggregated
    over the grid on its own (``worst``, ``mean`` or ``cvar``,
    :func:`~smcjax._tuning.robust.aggregate_costs`), and each constraint takes its worst value
    over the grid (it must hold on every scenario, as for a robust single-objective tune).
    """

    grid: GridCosts
    objectives: tuple = eqx.field(static=True)
    aggregate: str = eqx.field(static=True)
    cvar_level: float = eqx.field(static=True)

    @property
    def rollouts(self) -> int:
        return self.grid.rollouts

    def _one(self, vector, params, disturbance):
        grid = self.grid
        gains = gains_from_vector(vector, grid.names, dict(grid.fixed))
        t1 = grid.config.t1

        def measure_of(system):
            sol = rollout(system, gains, params, grid.x0, grid.config, save_trace=False)
            _, amounts = violations(sol.metrics, grid.constraints, grid.limits, t1)
            return objective_vector(sol.metrics, self.objectives), amounts

        loop = grid._loop(disturbance)
        if grid.keys is None:
            return measure_of(loop)
        values, amounts = jax.vmap(lambda key: measure_of(with_key(loop, key)))(grid.keys)
        return jnp.mean(values, axis=0), jnp.max(amounts, axis=0)

    def __call__(self, vector):
        values, amounts = self.grid._over_grid(self._one, vector)  # (D, V, M), (D, V, C)
        aggregated = jnp.stack(
            [
                aggregate_costs(values[..., k], self.aggregate, self.cvar_level)
                for k in range(len(self.objectives))
            ]
        )
        return aggregated, jnp.sum(jnp.max(amounts, axis=(0, 1)))


def robust_objectives_cost(scenario, objectives, names=None) -> GridObjectivesCost:
    """The :class:`GridObjectivesCost` of ``objectives`` over the scenario's ``[robust]``
    grid."""
    grid = robust_grid(scenario)
    return GridObjectivesCost(
        grid=grid_costs(scenario, names),
        objectives=parse_objectives(list(objectives)),
        aggregate=grid.aggregate,
        cvar_level=grid.cvar_level,
    )


@jax.jit
def evaluate_objectives(cost, vector):
    """``cost(vector)`` jitted: one rollout's objectives and total violation."""
    return cost(vector)


class ParetoChunks(CompiledChunks):
    """The :func:`~smcjax._tuning.tune.swarm_search` stepper of a MOPSO: the tune's compiled
    chunks, whose "best" history is the archive's size."""

    too_large_hint = "use fewer --particles"
    history_entry = int


def dominated_mask(values: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """(N,) bool, host side: which rows another row dominates (constrained domination, as
    :func:`smcjax.optim.dominates`), or repeats an earlier row."""
    n = len(values)
    out = np.zeros(n, dtype=bool)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            vi, vj = violation[i], violation[j]
            if vj <= 0 < vi or (0 < vj < vi):
                out[i] = True
            elif vj <= 0 and vi <= 0:
                if np.all(values[j] <= values[i]) and np.any(values[j] < values[i]):
                    out[i] = True
                elif j < i and np.array_equal(values[j], values[i]):
                    out[i] = True
            elif 0 < vj == vi and j < i and np.array_equal(values[j], values[i]):
                out[i] = True
    return out


@dataclasses.dataclass
class ParetoResult:
    """What a multi-objective tune found.

    Attributes
    ----------
    points : list of dict
        The front: ``{"gains" (every controller gain), "objectives" {name: value}}`` per
        non-dominated gain vector, sorted by the first objective; with constraints also
        ``"violation"`` (the total normalised violation, 0 where feasible).
    scenario_point : dict
        The objectives of the scenario's own gains (and their violation with constraints).
    history : list of int
        The archive's size after each iteration.
    """

    scenario: object
    names: tuple
    objectives: tuple
    points: list
    scenario_point: dict
    history: list
    seed: int
    particles: int
    iterations: int
    archive_size: int
    timing: dict
    constrained: bool = False
    robust: str | None = None

    @property
    def feasible(self) -> bool:
        """Whether the front meets the constraints (True without constraints)."""
        return not self.constrained or all(p["violation"] == 0 for p in self.points)

    def to_json(self) -> dict:
        """The PARETO.json document (schema ``smcjax.pareto/1``)."""
        checked = {"feasible": self.feasible} if self.constrained else {}
        if self.robust is not None:
            checked["robust"] = self.robust
        return pareto_document(
            self.scenario,
            self.objectives,
            self.points,
            smcjax_version=__version__,
            scenario_point=self.scenario_point,
            tuned=list(self.names),
            **checked,
            history=list(self.history),
            algorithm="mopso",
            seed=self.seed,
            particles=self.particles,
            iterations=self.iterations,
            archive_size=self.archive_size,
            timing=dict(self.timing),
        )


def tune_pareto(
    scenario,
    objectives=None,
    *,
    particles: int = 50,
    iterations: int = 90,
    seed: int = 0,
    archive_size: int = ARCHIVE_SIZE,
    checkpoint_every: int = 10,
    progress: Callable[[int, int, float], None] | None = None,
    devices: int | str = "auto",
    robust: bool = False,
) -> ParetoResult:
    """The Pareto front of ``objectives`` (default ``[tuning] objectives``) over the scenario's
    ``[tuning]`` gains, by :class:`smcjax.optim.MOPSO`.

    Parameters
    ----------
    scenario : Scenario
        With ``[tuning] bounds`` (and optionally ``constraints``).
    objectives : sequence of str, optional
        Two or three metrics of :data:`smcjax._spec.schema.PARETO_OBJECTIVES`.
    particles, iterations, seed : int
        Swarm size, iterations, PRNG seed (the same seed gives the same front bit for bit).
    archive_size : int
        The most points the front can have.
    progress : callable, optional
        ``progress(iteration, archive_size_now, rollouts_per_second)`` after each chunk.
    devices : int or "auto"
        Shard the swarm's rollouts over this many JAX devices (as ``tune``; ``"auto"`` keeps
        a robust grid on one device, as ``tune`` does).
    robust : bool
        Each objective the ``[robust]`` aggregate over the scenario's grid
        (:class:`GridObjectivesCost`) instead of its nominal value.
    """
    objectives = objectives if objectives is not None else scenario.tuning.objectives
    if not objectives:
        raise ConfigError(
            'a Pareto tune needs objectives: [tuning] objectives = ["ise", "chattering"] '
            "or --pareto ise,chattering"
        )
    objectives = parse_objectives(list(objectives), "objectives")
    if particles < 1 or iterations < 1 or archive_size < 1:
        raise ConfigError("particles, iterations and the archive size must be at least 1")
    names, bounds = search_bounds(scenario)
    optimizer = MOPSO(
        num_particles=particles,
        num_iterations=iterations,
        bounds=bounds,
        num_objectives=len(objectives),
        archive_size=archive_size,
    )
    if robust:
        cost = robust_objectives_cost(scenario, objectives, names)
        if devices == "auto":  # as tune: a grid's sharded costs differ in the last bits
            devices = 1
    else:
        cost = make_objectives_cost(scenario, objectives, names)
    steps = build_closed_loop(scenario)[3].num_steps
    devices = resolve_devices(devices, particles, cost.rollouts * steps, "particles")
    stepper = ParetoChunks(optimizer, cost, seed, devices, checkpoint_every)

    def after_chunk(state, history, length, elapsed):
        if progress is not None:
            progress(len(history), history[-1], length * particles / max(elapsed, 1e-12))

    with compile_events() as events:
        state, history, run_s = swarm_search(
            stepper, iterations, checkpoint_every, on_chunk=after_chunk
        )
        positions, _, _, valid = optimizer.front(state)
        members = np.asarray(positions)[np.asarray(valid)]
        measured = [evaluate_objectives(cost, jnp.asarray(v)) for v in members]
        own = np.asarray([scenario.controller.gains[n] for n in names], dtype=float)
        own_values, own_violation = evaluate_objectives(cost, jnp.asarray(own))
    constrained = bool(scenario.tuning.constraints)
    values = np.asarray([np.asarray(m[0]) for m in measured]).reshape(-1, len(objectives))
    violation = np.asarray([float(m[1]) for m in measured])
    finite = np.all(np.isfinite(values), axis=1) & np.isfinite(violation)
    keep = finite & ~dominated_mask(values, violation)
    order = sorted(np.flatnonzero(keep), key=lambda i: tuple(values[i]))
    points = []
    for i in order:
        point = {
            "gains": tuned_gains(scenario, names, members[i]),
            "objectives": dict(zip(objectives, map(float, values[i]), strict=True)),
        }
        if constrained:
            point["violation"] = float(violation[i])
        points.append(point)
    scenario_point = dict(zip(objectives, map(float, np.asarray(own_values)), strict=True))
    if constrained:
        scenario_point["violation"] = float(own_violation)
    return ParetoResult(
        scenario=scenario,
        names=names,
        objectives=objectives,
        points=points,
        scenario_point=scenario_point,
        history=history,
        seed=seed,
        particles=particles,
        iterations=iterations,
        archive_size=archive_size,
        timing={
            **events.summary(),
            "run_s": run_s,
            "rollouts": particles * iterations,
            "steps_per_rollout": steps,
            "devices": devices,
        },
        constrained=constrained,
        robust=scenario.robust["aggregate"] if robust else None,
    )
