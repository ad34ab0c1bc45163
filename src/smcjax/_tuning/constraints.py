"""Constrained tuning: the violations of ``[tuning] constraints``, Deb's rank key and the
refinement's penalty (docs/derivations.md, "Constrained tuning").

Violations
    Constraint i asks ``metric_i <= b_i``; its violation is normalised by its bound,
    ``v_i = max(m_i / b_i - 1, 0)``, so that seconds, newtons and counts add up to one
    dimensionless total ``V = sum_i v_i`` (a violation of 10 % of its bound weighs the same
    whatever the metric's units). A time that never occurs within the horizon (NaN) counts as
    ``max(t1 / b_i - 1, 0) + 1``, worse than any time the horizon can show (another NaN
    metric, of a diverged rollout, as +inf).
    :func:`smcjax._spec.schema.constraints.violation` is the same formula on the host.
Deb's rules as one number
    The swarm keeps its personal and global bests by comparing one fitness per particle
    (``smcjax.optim``), with NaN and infinities mapped to +inf. Deb's rules (a feasible
    particle beats an infeasible one; two feasible ones compare by cost, two infeasible ones
    by total violation) are a lexicographic order, written here as one number, the rank key

        r = J                           if V = 0,
        r = R (1 + V)                   if V > 0,

    with ``R = 1e150`` above any finite cost a rollout that has not diverged reaches (its
    divergence threshold stops it long before). A product, not a sum ``R + V``: in float64 a
    sum that large would round every violation away, while the product keeps V's relative
    precision, so two infeasible particles still compare by V. The optimisers are unchanged
    and a diverged rollout (J = +inf) is still the worst of all.
Refinement
    The gradient of the rank key carries no information across the boundary of the feasible
    set, so refinement follows the gradient of a smooth exterior penalty instead,
    ``P = J + mu J_0 sum_i v_i^2`` (C^1 in the metrics; ``J_0`` the start's cost so that
    ``mu`` is dimensionless), while every iterate is still judged by the rank key: the returned
    gains are never less feasible than the start, and among feasible ones never costlier.
"""

import jax.numpy as jnp

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.schema.constraints import EVENT_TIMES

# The rank key of an infeasible particle is INFEASIBLE_SCALE (1 + total violation).
INFEASIBLE_SCALE = 1e150
# The refinement penalty's mu (dimensionless: P = J + mu J_0 sum v_i^2).
PENALTY_WEIGHT = 1e3


def violations(metrics: dict, names: tuple, limits, t1):
    """``(values, violations)``, each ``(C,)``: the constrained metrics of one rollout (an event
    that never occurred as +inf) and their normalised violations.

    The NaN of a time that never occurred is replaced before the division (the double
    ``where``), so that the gradient of a violation is finite wherever the metric is.
    """
    if not names:
        return jnp.zeros(0), jnp.zeros(0)
    values, amounts = [], []
    for i, name in enumerate(names):
        bound = limits[i]
        value = jnp.asarray(metrics[name], dtype=float)
        never = jnp.isnan(value)
        safe = jnp.where(never, bound, value)
        amount = jnp.maximum(safe / bound - 1.0, 0.0)
        # NaN elsewhere means a rollout that diverged (whose cost is +inf anyway).
        penalty = jnp.maximum(t1 / bound - 1.0, 0.0) + 1.0 if name in EVENT_TIMES else jnp.inf
        amount = jnp.where(never, penalty, amount)
        values.append(jnp.where(never, jnp.inf, value))
        amounts.append(amount)
    return jnp.stack(values), jnp.stack(amounts)


def rank_key(cost, total_violation):
    """Deb's order as one fitness: the cost if feasible, else ``R (1 + V)`` (module
    docstring); +inf for a diverged rollout (a non-finite cost) whatever its violation."""
    key = jnp.where(total_violation > 0.0, INFEASIBLE_SCALE * (1.0 + total_violation), cost)
    return jnp.where(jnp.isfinite(cost), key, jnp.inf)


def is_infeasible_key(value: float) -> bool:
    """Whether a rank key (a swarm's best fitness) is an infeasible particle's."""
    return INFEASIBLE_SCALE <= value < float("inf")


def key_violation(value: float) -> float:
    """The total violation of an infeasible rank key (inverse of :func:`rank_key`)."""
    return value / INFEASIBLE_SCALE - 1.0
