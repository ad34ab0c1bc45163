"""Sensitivity of a gain vector's cost and metrics (``smcjax sensitivity``,
docs/refine-robust.md "Sensitivity").

Local, exact
    ``d cost / d p`` for every plant parameter p, by ``jax.grad`` through the fixed-step
    rollout at the nominal parameters (the true plant's parameter: the controller's model
    keeps its nominal value, as on the robust grid), with the elasticity ``(p / J) dJ/dp``
    (the percent change of the cost per percent change of p); and ``d metric / d gain`` for
    the cost and every reported metric, by ``jax.jacfwd`` (one tangent lane per tuned gain).
    An event time (settling, rise, reaching) is a grid time, piecewise constant in the
    gains: its derivative is 0 where it is defined (NaN where the event does not occur).
Global, variance-based
    Sobol first-order and total indices of the cost over the ``[robust]`` distribution (or
    uniform over its box; :mod:`smcjax._tuning.validate` draws them from their own seed
    stream). Two independent (N, k) sample matrices A and B of the k varied parameters and,
    for each i, ``A_B^i``, A with its column i from B: N (k + 2) rollouts, measured in one
    jitted ``jax.vmap`` (in batches of one shape). With ``f_A``, ``f_B`` and ``f_ABi`` their
    costs, Jansen's estimators (Saltelli et al. 2010, Table 2, (f) and (f)):

        V    = 1/(2N) sum (f_A - f_B)^2
        S_i  = 1 - 1/(2N) sum (f_B - f_ABi)^2 / V
        S_Ti = 1/(2N) sum (f_A - f_ABi)^2 / V

    The total variance is estimated from the pair differences, an unbiased estimate of
    Var(J) like the sample variance, but one that needs no mean and makes the estimators
    exact in the two cases that can be known in advance: a parameter the cost does not
    depend on has f_ABi = f_A, hence S_Ti = 0 exactly (and S_i = 0 to rounding); the one
    parameter a cost depends on alone has f_ABi = f_B, hence S_i = S_Ti = 1 to rounding.
    Rows with a non-finite cost (a diverged rollout) are left out, and counted. The
    confidence intervals are bootstrap percentile intervals: the N rows resampled with
    replacement ``resamples`` times.
"""

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.errors import ConfigError
from .._spec.text import quoted
from .validate import (
    DEFAULT_BATCH,
    REPORTED_METRICS,
    check_count,
    factors_from_unit,
    marginals,
    measure_draws,
    sample_measure,
    scenario_and_gains,
    stacked_params,
    unit_draws,
)

# The first word of the Sobol draws' seed sequence ("sob" in ASCII): apart from the
# validation draws and from every tuning seed (smcjax._tuning.validate).
SOBOL_STREAM = 0x736F62
DEFAULT_SOBOL_SAMPLES = 256
DEFAULT_RESAMPLES = 200
CONFIDENCE = 0.95


class SobolIndices(NamedTuple):
    """Sobol indices of the cost, one entry per varied parameter.

    Attributes
    ----------
    names : tuple of str
    first, total : (k,) arrays
        First-order and total indices.
    first_ci, total_ci : (k, 2) arrays
        Their bootstrap confidence intervals at ``level``.
    samples : int
        N, the rows of A and B.
    dropped : int
        Rows left out for a non-finite cost.
    level : float
    """

    names: tuple
    first: np.ndarray
    total: np.ndarray
    first_ci: np.ndarray
    total_ci: np.ndarray
    samples: int
    dropped: int
    level: float


def _jansen(f_a, f_b, f_ab):
    """``(S, S_T)`` of (..., N) costs (module docstring); the last axis is the rows."""
    variance = 0.5 * np.mean((f_a - f_b) ** 2, axis=-1)
    first = 1.0 - 0.5 * np.mean((f_b[..., None, :] - f_ab) ** 2, axis=-1) / variance[..., None]
    total = 0.5 * np.mean((f_a[..., None, :] - f_ab) ** 2, axis=-1) / variance[..., None]
    return first, total


def sobol_indices(
    f_a,
    f_b,
    f_ab,
    names=None,
    *,
    resamples: int = DEFAULT_RESAMPLES,
    level: float = CONFIDENCE,
    seed: int = 0,
) -> SobolIndices:
    """Jansen's Sobol estimators (module docstring) with bootstrap confidence intervals.

    Parameters
    ----------
    f_a, f_b : (N,) arrays
        The function at the rows of A and of B.
    f_ab : (k, N) array
        Row i: the function at the rows of ``A_B^i``.
    names : sequence of str, optional
        The k inputs' names (default ``x0``, ``x1``, ...).
    resamples : int
        Bootstrap resamples of the rows.
    level : float
        Confidence level of the intervals, in (0, 1).
    seed : int
        The bootstrap's seed.
    """
    f_a, f_b, f_ab = (np.asarray(v, dtype=float) for v in (f_a, f_b, f_ab))
    if f_ab.ndim != 2 or f_a.shape != f_b.shape or f_ab.shape[1:] != f_a.shape:
        raise ConfigError(
            f"sobol_indices needs f_a and f_b of shape (N,) and f_ab of shape (k, N), got "
            f"{f_a.shape}, {f_b.shape} and {f_ab.shape}"
        )
    if not 0.0 < level < 1.0:
        raise ConfigError(f"the confidence level must be in (0, 1), got {level}")
    resamples = check_count(resamples, "resamples")
    keep = np.isfinite(f_a) & np.isfinite(f_b) & np.all(np.isfinite(f_ab), axis=0)
    n = int(np.sum(keep))
    names = tuple(names) if names is not None else tuple(f"x{i}" for i in range(len(f_ab)))
    if n < 2:
        raise ConfigError(
            f"the Sobol indices need at least 2 rows with a finite cost, got {n} of "
            f"{f_a.size} (the others diverged)"
        )
    f_a, f_b, f_ab = f_a[keep], f_b[keep], f_ab[:, keep]
    if not np.any(f_a != f_b):
        raise ConfigError("the cost does not vary over the distribution: no Sobol indices")
    first, total = _jansen(f_a, f_b, f_ab)
    rows = np.random.default_rng(seed).integers(0, n, size=(resamples, n))
    boot_first, boot_total = _jansen(f_a[rows], f_b[rows], np.moveaxis(f_ab[:, rows], 0, 1))
    tails = [(1.0 - level) / 2.0, (1.0 + level) / 2.0]
    return SobolIndices(
        names=names,
        first=first,
        total=total,
        first_ci=np.nanquantile(boot_first, tails, axis=0).T,
        total_ci=np.nanquantile(boot_total, tails, axis=0).T,
        samples=int(f_a.size + np.sum(~keep)),
        dropped=int(np.sum(~keep)),
        level=level,
    )


class Sensitivity(NamedTuple):
    """The result of :func:`sensitivity`.

    Attributes
    ----------
    gains : dict
    cost : float
        The nominal cost (NaN without the local sensitivities).
    d_cost_d_params : dict of str to float
        ``dJ/dp`` for every plant parameter.
    elasticities : dict of str to float
        ``(p / J) dJ/dp``.
    d_metrics_d_gains : dict of str to dict of str to float
        ``{metric: {gain: d metric / d gain}}``, the cost first, for the tuned gains.
    sobol : SobolIndices or None
        None with ``sobol=False``.
    """

    gains: dict
    cost: float
    d_cost_d_params: dict
    elasticities: dict
    d_metrics_d_gains: dict
    sobol: SobolIndices | None

    def summary(self) -> dict:
        """JSON-ready (non-finite numbers as JSON's ``Infinity``/``NaN``, as the other
        commands' reports)."""
        out = {
            "gains": dict(self.gains),
            "cost": self.cost,
            "d_cost_d_params": self.d_cost_d_params,
            "elasticities": self.elasticities,
            "d_metrics_d_gains": self.d_metrics_d_gains,
            "sobol": None,
        }
        s = self.sobol
        if s is not None:
            out["sobol"] = {
                "samples": s.samples,
                "rollouts": s.samples * (len(s.names) + 2),
                "dropped": s.dropped,
                "level": s.level,
                "indices": {
                    name: {
                        "first": float(s.first[i]),
                        "first_ci": [float(v) for v in s.first_ci[i]],
                        "total": float(s.total[i]),
                        "total_ci": [float(v) for v in s.total_ci[i]],
                    }
                    for i, name in enumerate(s.names)
                },
            }
        return out


@jax.jit
def _d_cost_d_params(measure, vector):
    """``(cost, dJ/dparams)`` at the nominal parameters (reverse mode)."""
    return jax.value_and_grad(lambda params: measure(vector, params)["cost"])(measure.params)


@functools.partial(jax.jit, static_argnames="metrics")
def _d_metrics_d_gains(measure, vector, metrics):
    """``{metric: d metric / d gains}`` at the nominal parameters (forward mode, one lane
    per gain)."""
    return jax.jacfwd(lambda v: {k: measure(v)[k] for k in metrics})(vector)


def sensitivity(
    scenario_or_gains_doc,
    gains: dict | None = None,
    *,
    samples: int = DEFAULT_SOBOL_SAMPLES,
    seed: int = 0,
    resamples: int = DEFAULT_RESAMPLES,
    level: float = CONFIDENCE,
    batch: int = DEFAULT_BATCH,
    sobol: bool = True,
    local: bool = True,
    metrics=None,
    source: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Sensitivity:
    """Local sensitivities of the cost and metrics, and Sobol indices of the cost.

    Parameters
    ----------
    scenario_or_gains_doc : Scenario or dict
        A scenario or a GAINS.json document.
    gains : dict, optional
        Gains to analyse (any subset; the rest from the document or scenario).
    samples : int
        N, the rows of each Sobol sample matrix: N (k + 2) rollouts for k varied parameters.
    seed : int
        The Sobol draws' seed (their own stream) and the bootstrap's.
    resamples : int
        Bootstrap resamples for the confidence intervals.
    level : float
        Their confidence level.
    batch : int
        Rollouts per vmapped call (memory; the result does not depend on it).
    sobol : bool
        Compute the Sobol indices, over the ``[robust]`` distribution, else its box
        ``vary`` uniformly, else every plant parameter uniform within +-10 %
        (:func:`smcjax._tuning.validate.default_marginals`).
    local : bool
        Compute the local sensitivities (``local=False``: the Sobol indices only; the
        derivatives are then None and empty).
    metrics : sequence of str, optional
        The metrics differentiated by the gains, ``"cost"`` and any of
        :data:`smcjax._tuning.validate.REPORTED_METRICS`, or ``"all"`` (default: the cost
        and the scenario's constrained metrics). Each one adds its tangents to the
        forward-mode program, which XLA compiles once (tens of seconds for all of them on
        the pendulum's sampled loop); ``()`` skips them.
    source : str, optional
        The file the gains document was read from.
    progress : callable, optional
        Called as ``progress(rollouts_done, rollouts)`` after each Sobol batch.
    """
    samples = check_count(samples, "samples", 2)
    seed = check_count(seed, "seed", 0, 2**63 - 1)
    batch = check_count(batch, "batch")
    scenario = scenario_and_gains(scenario_or_gains_doc, "sensitivity", source)
    if gains:
        scenario = scenario.replace(gains={**scenario.controller.gains, **gains})
    reported = ("cost", *REPORTED_METRICS)
    if metrics is None:
        metrics = ("cost", *scenario.tuning.constraints)
    elif metrics == "all":
        metrics = reported
    metrics = tuple(metrics)
    unknown = sorted(set(metrics) - set(reported))
    if unknown:
        raise ConfigError(
            f"unknown metric {quoted(', '.join(map(repr, unknown)))[1:-1]} to differentiate; "
            f"valid: {', '.join(reported)}"
        )
    metrics = tuple(m for m in reported if m in metrics)
    measure, vector = sample_measure(scenario)
    nominal = scenario.plant.parameters()
    cost, d_cost, elasticities, d_gains = float("nan"), {}, {}, {}
    if local:
        cost, d_params = jax.device_get(_d_cost_d_params(measure, vector))
        cost = float(cost)
        d_cost = {name: float(getattr(d_params, name)) for name in nominal._fields}
        elasticities = {
            name: float(getattr(nominal, name) * d / cost) if cost != 0.0 else float("nan")
            for name, d in d_cost.items()
        }
        if metrics:
            d_gains = jax.device_get(_d_metrics_d_gains(measure, vector, metrics))
    else:
        metrics = ()
    per_gain = {
        metric: {name: float(d_gains[metric][i]) for i, name in enumerate(measure.names)}
        for metric in metrics
    }
    indices = None
    if sobol:
        laws = marginals(scenario)
        names = list(laws)
        k = len(names)
        unit = unit_draws(2 * samples, k, seed, SOBOL_STREAM)
        a, b = unit[:samples], unit[samples:]
        # Rows: A, B, then A_B^1 .. A_B^k, measured in one vmapped evaluation.
        blocks = [a, b]
        for i in range(k):
            mixed = a.copy()
            mixed[:, i] = b[:, i]
            blocks.append(mixed)
        factors = factors_from_unit(np.concatenate(blocks), laws)
        params = stacked_params(scenario, names, factors)
        count = len(factors)
        costs = measure_draws(measure, vector, params, count, min(batch, count), progress)[
            "cost"
        ].reshape(k + 2, samples)
        indices = sobol_indices(
            costs[0], costs[1], costs[2:], names, resamples=resamples, level=level, seed=seed
        )
    return Sensitivity(
        gains=dict(scenario.controller.gains),
        cost=cost,
        d_cost_d_params=d_cost,
        elasticities=elasticities,
        d_metrics_d_gains=per_gain,
        sobol=indices,
    )


def format_sensitivity(summary: dict) -> str:
    """The summary as text: the local sensitivities, then the Sobol indices."""
    lines = []
    if summary["d_cost_d_params"]:
        lines.append(f"cost {summary['cost']:.8g} at the nominal parameters")
        lines.append("  d cost / d parameter (elasticity: % cost per % parameter)")
        for name, value in summary["d_cost_d_params"].items():
            lines.append(f"    {name:<8} {value:>14.6g}  ({summary['elasticities'][name]:.4g})")
    if summary["d_metrics_d_gains"]:
        gains = list(next(iter(summary["d_metrics_d_gains"].values())))
        lines.append("  d metric / d gain")
        lines.append("    " + f"{'':<20}" + "".join(f"{g:>13}" for g in gains))
        for metric, row in summary["d_metrics_d_gains"].items():
            lines.append("    " + f"{metric:<20}" + "".join(f"{row[g]:>13.5g}" for g in gains))
    sobol = summary["sobol"]
    if sobol is None:
        lines.append("  Sobol indices: not computed (--no-sobol)")
        return "\n".join(lines)
    percent = f"{100 * sobol['level']:g} %"
    lines.append(
        f"  Sobol indices of the cost ({sobol['samples']:,} rows, {sobol['rollouts']:,} "
        f"rollouts, {sobol['dropped']} dropped; {percent} bootstrap intervals)"
    )
    for name, entry in sobol["indices"].items():
        lo, hi = entry["first_ci"]
        tlo, thi = entry["total_ci"]
        lines.append(
            f"    {name:<8} first {entry['first']:.4f} [{lo:.4f}, {hi:.4f}]   "
            f"total {entry['total']:.4f} [{tlo:.4f}, {thi:.4f}]"
        )
    return "\n".join(lines)
