"""Robust tuning: one cost over a grid of plant-parameter and disturbance variants.

A scenario's ``[robust]`` table (``docs/refine-robust.md``) names

- the plant parameters to vary and by how much, relative to their nominal values:
  ``vary = { m = 0.1, l = 0.1 }`` is the box m in [0.9, 1.1] m_nominal, l likewise, taken at
  its 2^k corners (``method = "corners"``, the default) or at ``samples`` Latin-hypercube
  points (``method = "lhs"``, with ``seed``);
- a list of disturbance variants, each written like ``[disturbance]`` (default: the
  scenario's own disturbance);
- how the grid's costs become one number: ``aggregate = "worst"`` (the default, minimax),
  ``"mean"``, or ``"cvar"``, the mean of the worst ``1 - cvar_level`` fraction of scenarios.

Only the true plant varies: the controller's model keeps the nominal parameters
(``ClosedLoop.model``, as ``build_closed_loop(..., nominal_model=True)`` sets it), as it would
on the rig; the plant's own ``model_params`` still applies (the tank's controller never knows the
leak). The table is validated by the schema (``smcjax._spec.schema.parse_robust``). The grid is
every parameter variant under every disturbance variant.

:func:`grid_costs` evaluates one gain vector on the whole grid in one traced call: a
``jax.vmap`` over the stacked parameter variants inside a ``jax.vmap`` over the disturbance
variants of one kind (their stacked pytrees), one such block per kind. ``tune`` vmaps it over
the swarm, so one jitted call evaluates particles x scenarios.
"""

import dataclasses
import itertools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._sim.build import build_closed_loop, build_disturbance
from .._sim.sensor import without_key
from .._sim.simulate import rollout
from .._spec.errors import ConfigError
from .._spec.schema import AGGREGATES as AGGREGATES
from .._spec.schema import parse_robust as parse_robust
from .constraints import rank_key, violations
from .cost import (
    AbstractCost,
    as_data,
    constraint_limits,
    gains_from_vector,
    mean_over_noise,
    noise_keys,
    objective_value,
    untuned_gains,
    worst_over_noise,
)
from .programs import evaluate
from .resources import check_fits
from .sharding import resolve_devices, shard_batch

# Host memory one grid scenario takes while the grid is built and evaluated: its factors and
# parameters as Python objects (0.67 to 0.94 kB measured for 10^4 to 10^5 samples of two
# varied parameters) and its share of the vmapped forward rollout (about 0.15 kB);
# benchmarks/results/memory.md. Grids whose estimate exceeds the free memory are refused.
GRID_BYTES_PER_VARIANT = 1200


@dataclasses.dataclass(frozen=True)
class RobustGrid:
    """The scenarios of a ``[robust]`` table.

    Attributes
    ----------
    factors : tuple of dict
        Per parameter variant, the factor on each varied parameter (1 +- fraction at a
        corner).
    params : NamedTuple of (V,) arrays
        The true plant's parameters of the V variants, stacked for ``jax.vmap``.
    disturbances : tuple of dict
        The disturbance variants, as ``[disturbance]`` tables.
    aggregate : str
    cvar_level : float
    """

    factors: tuple
    params: NamedTuple
    disturbances: tuple
    aggregate: str
    cvar_level: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(disturbance variants, parameter variants)``, the shape of :func:`grid_costs`."""
        return len(self.disturbances), len(self.factors)


def _variant_factors(robust: dict) -> list[dict]:
    names = list(robust["vary"])
    fractions = np.array([robust["vary"][n] for n in names])
    if robust["method"] == "corners":
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=len(names))))
        factors = 1.0 + signs * fractions
    else:
        # One sample per stratum of every axis, the strata matched by random permutations.
        n = robust["samples"]
        rng = np.random.default_rng(robust["seed"])
        unit = np.stack([(rng.permutation(n) + rng.random(n)) / n for _ in names], axis=1)
        factors = 1.0 - fractions + 2.0 * fractions * unit
    return [dict(zip(names, map(float, row), strict=True)) for row in factors]


def robust_grid(scenario) -> RobustGrid:
    """The parameter and disturbance variants of the scenario's ``[robust]`` table.

    Raises
    ------
    ConfigError
        If the scenario has no ``[robust]`` table.
    """
    robust = scenario.robust
    if not robust:
        raise ConfigError(
            "the scenario has no [robust] table; add e.g. [robust] vary = { m = 0.1 } "
            "aggregate = 'worst'"
        )
    if not robust["vary"] and "disturbances" not in robust:
        raise ConfigError(
            "the [robust] table has only a distribution, which validate and sensitivity "
            "sample; a robust tune needs a grid: add vary = { m = 0.1 } or disturbances"
        )
    count = (
        2 ** len(robust["vary"]) if robust["method"] == "corners" else robust["samples"]
    ) * len(robust.get("disturbances", [None]))
    check_fits(
        count * GRID_BYTES_PER_VARIANT,
        f"a robust grid of {count:,} scenarios",
        "use fewer robust.samples or disturbance variants",
    )
    nominal = scenario.plant.parameters()
    factors = _variant_factors(robust)
    variants = [
        nominal._replace(**{k: getattr(nominal, k) * f for k, f in factor.items()})
        for factor in factors
    ]
    params = jax.tree.map(lambda *values: jnp.asarray(values, dtype=float), *variants)
    disturbances = robust.get("disturbances", [scenario.disturbance.to_dict()])
    return RobustGrid(
        factors=tuple(factors),
        params=params,
        disturbances=tuple(disturbances),
        aggregate=robust["aggregate"],
        cvar_level=robust.get("cvar_level", 0.9),
    )


def aggregate_costs(costs, aggregate: str = "worst", cvar_level: float = 0.9):
    """One number from the grid's costs: their ``mean``, ``worst`` (max) or ``cvar``.

    ``cvar`` is the conditional value at risk at ``cvar_level``: the mean of the worst
    ``(1 - cvar_level) n`` of the n costs, the boundary one weighted by its fraction (so it is
    the worst cost when that tail holds one scenario or less). Any infinite cost (a diverged
    rollout) makes every aggregate infinite.
    """
    costs = jnp.ravel(costs)
    if aggregate == "mean":
        return jnp.mean(costs)
    if aggregate == "worst":
        return jnp.max(costs)
    if aggregate != "cvar":
        raise ConfigError(
            f"unknown robust aggregate {aggregate!r}; valid: {', '.join(AGGREGATES)}"
        )
    tail = (1.0 - cvar_level) * costs.size
    weights = np.clip(tail - np.arange(costs.size), 0.0, 1.0) / tail
    ranked = jnp.sort(costs)[::-1]
    value = jnp.sum(weights * jnp.where(weights > 0.0, ranked, 0.0))
    return jnp.where(jnp.all(jnp.isfinite(costs)), value, jnp.inf)


class GridCosts(AbstractCost):
    """``f(vector) -> (D, V)`` costs of one gain vector on every scenario of a robust grid.

    A pytree (like :class:`smcjax._tuning.cost.ScenarioCost`): the parameter variants, the stacked
    disturbance variants and x0 are data, the closed loop and the grid's layout structure,
    so grids of the same shape share compiled programs. The controller's model (the nominal
    parameters) is data too, taken out of the static closed loop: grids around other nominal
    values share programs as well.
    """

    params: object
    disturbances: list
    model: object
    x0: jax.Array
    weights: dict
    config: object
    system: object = eqx.field(static=True)
    fixed: tuple = eqx.field(static=True)
    names: tuple = eqx.field(static=True)
    objective: str = eqx.field(static=True)
    groups: tuple = eqx.field(static=True)
    num_params: int = eqx.field(static=True)
    devices: int = eqx.field(static=True)
    # The sensor's noise realisations (smcjax._tuning.cost.noise_keys), None without noise.
    keys: jax.Array | None = None
    # [tuning] constraints: names (structure) and bounds (data), as in ScenarioCost.
    constraints: tuple = eqx.field(static=True, default=())
    limits: jax.Array | None = None

    @property
    def rollouts(self) -> int:
        """Rollouts per evaluation: the grid's size (times the noise realisations)."""
        noise = 1 if self.keys is None else int(self.keys.shape[0])
        return noise * self.num_params * sum(len(indices) for indices in self.groups)

    def _loop(self, disturbance):
        return eqx.tree_at(
            lambda s: (s.disturbance, s.model),
            self.system,
            (disturbance, self.model),
            is_leaf=lambda node: node is None,
        )

    def _one(self, vector, params, disturbance):
        gains = gains_from_vector(vector, self.names, dict(self.fixed))
        loop = self._loop(disturbance)

        def cost_of(system):
            sol = rollout(system, gains, params, self.x0, self.config, save_trace=False)
            return objective_value(sol.metrics, self.objective, self.weights, self.config.t1)

        return mean_over_noise(cost_of, loop, self.keys)

    def _measure_one(self, vector, params, disturbance):
        gains = gains_from_vector(vector, self.names, dict(self.fixed))
        t1 = self.config.t1

        def measure_of(system):
            sol = rollout(system, gains, params, self.x0, self.config, save_trace=False)
            cost = objective_value(sol.metrics, self.objective, self.weights, t1)
            return (cost, *violations(sol.metrics, self.constraints, self.limits, t1))

        return worst_over_noise(measure_of, self._loop(disturbance), self.keys)

    def __call__(self, vector):
        return self._over_grid(self._one, vector)

    def measure(self, vector):
        """``((D, V) costs, (D, V, C) values, (D, V, C) violations)`` on every scenario of the
        grid (the constraints' worst over the noise realisations)."""
        return self._over_grid(self._measure_one, vector)

    def _over_grid(self, one, vector):
        """``one(vector, params, disturbance)`` on every scenario, as (D, V, ...) arrays."""
        over_params = shard_batch(
            jax.vmap(one, in_axes=(None, 0, None)),
            self.devices,
            self.num_params,
            "robust parameter variants",
            batched_argnums=(1,),
        )
        rows = [
            jax.vmap(over_params, in_axes=(None, None, 0), axis_size=len(indices))(
                vector, self.params, stacked
            )
            for indices, stacked in zip(self.groups, self.disturbances, strict=True)
        ]
        order = np.argsort(np.concatenate(self.groups))
        return jax.tree.map(lambda *parts: jnp.concatenate(parts)[order], *rows)


def grid_costs(scenario, names=None, *, devices: int | str = 1) -> GridCosts:
    """``f(vector) -> (D, V)`` costs of one gain vector on every scenario of the grid.

    Row i is the i-th disturbance variant, column j the j-th parameter variant
    (:class:`RobustGrid`). The function is pure and traceable; ``devices > 1`` shards the V
    parameter variants over that many devices (V must be a multiple of it), ``"auto"`` over
    as many as pay off (:func:`smcjax._tuning.sharding.auto_devices`).
    """
    grid = robust_grid(scenario)
    tuning = scenario.tuning
    system, _, x0, config = build_closed_loop(scenario, nominal_model=True)
    built = [build_disturbance(spec) for spec in grid.disturbances]
    # Disturbance variants of one kind share a pytree structure: stack them and vmap. The
    # closed loop's own disturbance is a placeholder (each group brings its own).
    groups: dict = {}
    for index, disturbance in enumerate(built):
        groups.setdefault(jax.tree.structure(disturbance), []).append(index)
    stacked = [
        jax.tree.map(lambda *leaves: jnp.asarray(leaves), *[built[i] for i in ix])
        for ix in groups.values()
    ]
    num_params = len(grid.factors)
    rollouts = num_params * len(built)
    names = tuple(names if names is not None else tuning.names)
    constraints, limits = constraint_limits(tuning)
    model = as_data(system.model)
    system = without_key(eqx.tree_at(lambda s: s.model, system, None))
    return GridCosts(
        params=grid.params,
        disturbances=stacked,
        model=model,
        x0=jnp.asarray(x0, dtype=float),
        weights=as_data(dict(tuning.weights)),
        config=config,
        system=system,
        fixed=untuned_gains(scenario, names),
        names=names,
        objective=tuning.objective,
        keys=noise_keys(scenario),
        constraints=constraints,
        limits=limits,
        groups=tuple(tuple(ix) for ix in groups.values()),
        num_params=num_params,
        devices=resolve_devices(
            devices,
            num_params,
            config.num_steps * rollouts // num_params,
            "robust parameter variants",
        ),
    )


class RobustCost(AbstractCost):
    """``f(vector) -> scalar``: the ``[robust]`` aggregate of a :class:`GridCosts` (a pytree)."""

    costs: GridCosts
    aggregate: str = eqx.field(static=True)
    cvar_level: float = eqx.field(static=True)

    @property
    def rollouts(self) -> int:
        return self.costs.rollouts

    @property
    def constraints(self) -> tuple:
        return self.costs.constraints

    def __call__(self, vector):
        if self.constraints:  # Deb's rules on the grid's worst violations
            cost, _, amounts = self.measure(vector)
            return rank_key(cost, jnp.sum(amounts))
        return aggregate_costs(self.costs(vector), self.aggregate, self.cvar_level)

    def measure(self, vector):
        """``(aggregate cost, (C,) values, (C,) violations)``: the constraints' worst case over
        the grid (each must hold on every scenario)."""
        costs, values, amounts = self.costs.measure(vector)
        cost = aggregate_costs(costs, self.aggregate, self.cvar_level)
        return cost, jnp.max(values, axis=(0, 1)), jnp.max(amounts, axis=(0, 1))


def robust_cost(scenario, names=None, *, devices: int | str = 1) -> RobustCost:
    """``f(vector) -> scalar``: the ``[robust]`` aggregate of :func:`grid_costs`.

    Pass it as ``cost_fn`` to :func:`smcjax.tune` or :func:`smcjax.refine`.
    """
    grid = robust_grid(scenario)
    return RobustCost(
        grid_costs(scenario, names, devices=devices), grid.aggregate, grid.cvar_level
    )


def robust_report(scenario, gains: dict) -> dict:
    """The cost of ``gains`` on every scenario of the grid, and their aggregate (JSON-ready)."""
    scenario = scenario.replace(gains=gains)
    grid = robust_grid(scenario)
    names = scenario.tuning.names
    vector = jnp.asarray([scenario.controller.gains[n] for n in names])
    costs = np.asarray(evaluate(grid_costs(scenario, names), vector))
    nominal = scenario.plant.parameters()
    entries = [
        {
            "disturbance": disturbance,
            "factors": factors,
            "params": {k: getattr(nominal, k) * f for k, f in factors.items()},
            "cost": float(costs[i, j]),
        }
        for i, disturbance in enumerate(grid.disturbances)
        for j, factors in enumerate(grid.factors)
    ]
    report = {
        "aggregate": grid.aggregate,
        "value": float(aggregate_costs(costs, grid.aggregate, grid.cvar_level)),
        "worst": float(np.max(costs)),
        "mean": float(np.mean(costs)),
        "shape": list(grid.shape),
        "scenarios": entries,
    }
    if grid.aggregate == "cvar":
        report["cvar_level"] = grid.cvar_level
    return report


def _describe_disturbance(spec: dict) -> str:
    if spec["kind"] == "sum":
        return " + ".join(_describe_disturbance(term) for term in spec["terms"]) or "none"
    fields = ", ".join(f"{k}={v:g}" for k, v in spec.items() if k != "kind")
    return f"{spec['kind']}({fields})" if fields else spec["kind"]


def format_robust_report(report: dict) -> str:
    """The report as text: one line per scenario, then the aggregate."""
    rows = [
        (
            " ".join(f"{k}={v:.6g}" for k, v in entry["params"].items()) or "nominal",
            _describe_disturbance(entry["disturbance"]),
            entry["cost"],
        )
        for entry in report["scenarios"]
    ]
    width = max(len(r[0]) for r in rows)
    lines = [f"robust grid: {report['shape'][1]} parameter x {report['shape'][0]} disturbance"]
    lines += [f"  {params:<{width}}  {dist:<28} {cost:.8g}" for params, dist, cost in rows]
    level = f" at {report['cvar_level']:g}" if report["aggregate"] == "cvar" else ""
    lines.append(f"  {report['aggregate']}{level}: {report['value']:.8g}")
    return "\n".join(lines)
