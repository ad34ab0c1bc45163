"""Tuning objectives and the batched swarm cost: the tuner's hot path."""

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp

from . import _jax_setup  # noqa: F401  (float64 before any array)
from ._errors import ConfigError
from ._schema import OBJECTIVES as OBJECTIVES
from ._schema import WEIGHTED_TERMS as WEIGHTED_TERMS
from ._simulate import rollout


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


def gains_from_vector(vector, names: Sequence[str], fixed: dict) -> dict:
    """Gains dict with ``names`` taken from ``vector`` and the rest from ``fixed``."""
    gains = {name: jnp.asarray(value, dtype=float) for name, value in fixed.items()}
    for i, name in enumerate(names):
        gains[name] = vector[..., i]
    return gains


def make_cost(scenario, names: Sequence[str] | None = None, objective: str | None = None):
    """The cost of one gain vector: ``f(vector, params) -> scalar`` (not jitted).

    ``names`` defaults to the scenario's tuned gains (its ``[tuning].bounds``), ``objective``
    to the scenario's objective. ``params`` defaults to the scenario's plant parameters, so
    the same function serves the robust grid (vmapped over parameters).
    """
    system, params0, x0, config = scenario.build()
    tuning = scenario.tuning
    names = tuple(names if names is not None else tuning.names)
    objective = check_objective(objective or tuning.objective)
    weights = dict(tuning.weights)
    fixed = dict(scenario.controller.gains)

    def cost(vector, params=params0):
        gains = gains_from_vector(vector, names, fixed)
        sol = rollout(system, gains, params, x0, config, save_trace=False)
        return objective_value(sol.metrics, objective, weights, config.t1)

    return cost


def swarm_cost(
    scenario, names: Sequence[str] | None = None, objective: str | None = None
) -> Callable[[jax.Array], jax.Array]:
    """One jitted call that evaluates a whole swarm: ``(P, D) gains -> (P,) costs``.

    ``jax.vmap`` over particles of the fixed-step rollout, no trajectories stored.
    """
    # Plain jax.jit: the closed loop is closed over, the vectors are the only argument, and
    # its dispatch is a tenth of a 50-particle swarm call cheaper than equinox's filter_jit.
    batched = jax.jit(jax.vmap(make_cost(scenario, names, objective)))

    def evaluate(vectors):
        # An array made before smcjax enabled float64 would silently run in float32.
        if not (isinstance(vectors, jax.Array) and vectors.dtype == jnp.float64):
            vectors = jnp.asarray(vectors, dtype=jnp.float64)
        return batched(vectors)

    return evaluate
