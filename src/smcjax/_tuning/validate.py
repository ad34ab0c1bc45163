"""Monte Carlo validation: a gain vector's cost and metrics over fresh draws of the plant's
parameters (``smcjax validate``, docs/refine-robust.md "Monte Carlo validation").

Draws
    Each varied parameter is ``p = p0 f`` with a factor f drawn from the scenario's
    ``[robust] distribution`` (``normal``: ``f = 1 + std z``; ``uniform``: ``f`` uniform in
    ``[1 - rel, 1 + rel]``; ``smcjax._spec.schema.robust``), or, for a scenario with only the
    box ``vary``, uniformly in that box. The draws come from their own seed stream,
    ``numpy.random.default_rng([VALIDATION_STREAM, seed])``: a seed sequence of two words,
    never the one word ``seed`` that the Latin-hypercube grid and the swarm start from, so
    that no validation sample is a tuning sample (held out) whatever the two seeds.
What one sample measures
    As on the robust grid (``smcjax._tuning.robust``): only the true plant varies, the
    controller's model keeps the nominal parameters; the scenario's own ``[disturbance]``
    and its sensor's noise realisations (the cost's mean over them, each metric's worst
    over them). The cost is the tuning objective, +inf for a diverged rollout. A diverged or
    NaN rollout is data: it is counted, its cost and metrics are +inf, and it meets no
    constraint. A time that never occurs within the horizon (a loop that never settles) is
    +inf as well: it is worse than any time the horizon shows.
Batches
    The samples run ``batch`` at a time through one jitted ``jax.vmap`` over the parameter
    draws (:func:`measure_batch`); the last batch is padded with copies of its last draw,
    so every batch has the same shape and the program compiles once.
"""

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._sim.sensor import with_key
from .._sim.simulate import rollout
from .._spec.errors import ConfigError
from .._spec.schema import CONSTRAINT_METRICS, GAINS_SCHEMA, Scenario, scenario_from_gains_document
from .._spec.text import quoted
from .constraints import violations
from .cost import ScenarioCost, gains_from_vector, make_cost, objective_value

# The first word of the validation draws' seed sequence (module docstring): "val" in ASCII.
VALIDATION_STREAM = 0x76616C
# The metrics reported: every one better when smaller (the constrainable ones), so that a
# percentile and a worst case read the same way for all of them.
REPORTED_METRICS = CONSTRAINT_METRICS
PERCENTILES = (5, 50, 95)
DEFAULT_BATCH = 256
# The relative half-width of every parameter's uniform draw where the scenario gives no
# distribution: the thesis's +-10 % variations.
DEFAULT_SPREAD = 0.1
MAX_SAMPLES = 10**7


def scenario_and_gains(source, what: str, path: str | None = None) -> Scenario:
    """The scenario (with its gains) of a :class:`Scenario` or a GAINS document."""
    if isinstance(source, Scenario):
        return source
    if not isinstance(source, dict) or source.get("schema") != GAINS_SCHEMA:
        found = source.get("schema") if isinstance(source, dict) else type(source).__name__
        raise ConfigError(
            f"{what} needs a Scenario or a gains document of schema {GAINS_SCHEMA!r}, "
            f"got {quoted(found)}"
        )
    scenario, _ = scenario_from_gains_document(source, path or "the gains document")
    return scenario


class Marginal(NamedTuple):
    """The distribution of one varied parameter's factor ``f`` (``p = p0 f``)."""

    kind: str  # "normal" or "uniform"
    width: float  # normal: the relative std; uniform: the relative half-width


def marginals(scenario) -> dict[str, Marginal]:
    """``{parameter: Marginal}``: the ``[robust] distribution``, else the box ``vary`` as
    uniform factors, else :func:`default_marginals`."""
    declared = _declared_marginals(scenario)
    return default_marginals(scenario) if declared is None else declared


def _declared_marginals(scenario) -> dict[str, Marginal] | None:
    """The marginals the ``[robust]`` table declares (its distribution, else its box), or
    None where it declares neither."""
    robust = scenario.robust or {}
    if "distribution" in robust:
        return {
            name: Marginal(d["kind"], d["std"] if d["kind"] == "normal" else d["rel"])
            for name, d in robust["distribution"].items()
        }
    if robust.get("vary"):
        return {name: Marginal("uniform", rel) for name, rel in robust["vary"].items()}
    return None


def default_marginals(scenario) -> dict[str, Marginal]:
    """Without a ``[robust]`` distribution or box: every plant parameter of a non-zero
    nominal value (but the singularity floor ``g_min``, a setting of the law's division
    rather than physics) uniform within +-:data:`DEFAULT_SPREAD`, the thesis's parameter
    variations."""
    nominal = scenario.plant.parameters()
    return {
        name: Marginal("uniform", DEFAULT_SPREAD)
        for name in nominal._fields
        if name != "g_min" and float(getattr(nominal, name)) != 0.0
    }


def describe_marginals(scenario) -> str | None:
    """One line saying what is drawn where the scenario does not say it (None where it
    does)."""
    if _declared_marginals(scenario) is not None:
        return None
    names = ", ".join(default_marginals(scenario))
    return (
        f"no [robust] distribution or box: drawing {names} uniform within "
        f"+-{100 * DEFAULT_SPREAD:g} % (add [robust] distribution = {{ ... }} to choose)"
    )


def factors_from_unit(unit: np.ndarray, laws: dict[str, Marginal]) -> np.ndarray:
    """The ``(n, k)`` factors of ``(n, k)`` points of the open unit cube (inverse CDFs)."""
    columns = []
    for j, law in enumerate(laws.values()):
        u = unit[:, j]
        if law.kind == "normal":
            columns.append(1.0 + law.width * np.asarray(jax.scipy.special.ndtri(u)))
        else:
            columns.append(1.0 + law.width * (2.0 * u - 1.0))
    return np.stack(columns, axis=1)


def unit_draws(n: int, k: int, seed: int, stream: int = VALIDATION_STREAM) -> np.ndarray:
    """``(n, k)`` uniform draws in (0, 1) from ``stream`` (the validation stream by default)
    of ``seed``."""
    rng = np.random.default_rng([stream, seed])
    # random() is in [0, 1): 1 - it is in (0, 1], and 0 < u < 1 keeps ndtri finite.
    return np.clip(1.0 - rng.random((n, k)), np.finfo(float).tiny, 1.0 - np.finfo(float).eps)


def stacked_params(scenario, names, factors: np.ndarray):
    """The plant's parameters with ``names`` scaled by ``factors`` (n, k), as a NamedTuple of
    (n,) arrays for ``jax.vmap``."""
    nominal = scenario.plant.parameters()
    columns = {name: np.full(len(factors), float(v)) for name, v in nominal._asdict().items()}
    for j, name in enumerate(names):
        columns[name] = columns[name] * factors[:, j]
    return type(nominal)(**{k: jnp.asarray(v) for k, v in columns.items()})


class SampleMeasure(eqx.Module):
    """``measure(vector, params) -> {"cost", metric...}`` of one gain vector on one draw of
    the true plant's parameters (the controller's model nominal): the tuning cost's
    rollout (:class:`smcjax._tuning.cost.ScenarioCost`, whose parameters, x0 and weights are
    data) with every reported metric beside the cost."""

    cost: ScenarioCost

    @property
    def params(self):
        """The nominal parameters (the draws' default)."""
        return self.cost.params

    @property
    def names(self) -> tuple:
        """The gains the vector holds."""
        return self.cost.names

    def _one(self, system, vector, params) -> dict:
        c = self.cost
        gains = gains_from_vector(vector, c.names, dict(c.fixed))
        sol = rollout(system, gains, params, c.x0, c.config, save_trace=False)
        out = {"cost": objective_value(sol.metrics, c.objective, c.weights, c.config.t1)}
        out.update(
            {name: jnp.asarray(sol.metrics[name], dtype=float) for name in REPORTED_METRICS}
        )
        out["diverged"] = jnp.asarray(sol.metrics["diverged"])
        if c.constraints:
            out["violations"] = violations(sol.metrics, c.constraints, c.limits, c.config.t1)[1]
        return out

    def __call__(self, vector, params=None) -> dict:
        params = self.params if params is None else params
        system, keys = self.cost.system, self.cost.keys
        if keys is None:
            out = self._one(system, vector, params)
        else:  # the cost's mean over the noise realisations, every metric's worst
            runs = jax.vmap(lambda key: self._one(with_key(system, key), vector, params))(keys)
            out = {k: jnp.max(v, axis=0) for k, v in runs.items()}
            out["cost"] = jnp.mean(runs["cost"])
            out["diverged"] = jnp.any(runs["diverged"])
        bad = out["diverged"] | ~jnp.isfinite(out["cost"])
        out["diverged"] = bad
        out["cost"] = jnp.where(bad, jnp.inf, out["cost"])
        for name in REPORTED_METRICS:  # NaN: an event that never occurred, or divergence
            value = out[name]
            out[name] = jnp.where(bad | jnp.isnan(value), jnp.inf, value)
        if self.cost.constraints:
            out["violations"] = jnp.where(bad, jnp.inf, out["violations"])
        return out


def sample_measure(scenario) -> tuple[SampleMeasure, jax.Array]:
    """``(measure, vector)``: the :class:`SampleMeasure` of the scenario and its tuned gains
    (the ``[tuning]`` bounds' names, or every gain without bounds) as a vector."""
    gains = scenario.controller.gains
    names = tuple(scenario.tuning.names) or tuple(gains)
    measure = SampleMeasure(make_cost(scenario, names, nominal_model=True))
    return measure, jnp.asarray([float(gains[n]) for n in names])


@jax.jit
def measure_batch(measure, vector, params):
    """``measure(vector, p)`` for every draw p of the stacked ``params``: one program per
    measure structure and batch size."""
    return jax.vmap(measure, in_axes=(None, 0))(vector, params)


def measure_draws(measure, vector, params, count: int, batch: int, progress=None) -> dict:
    """:func:`measure_batch` over ``count`` stacked draws, ``batch`` at a time (the last
    batch padded), as NumPy arrays of length ``count``."""
    parts = []
    for start in range(0, count, batch):
        stop = min(start + batch, count)
        index = np.minimum(np.arange(start, start + batch), stop - 1)
        chunk = jax.tree.map(lambda a, ix=index: a[ix], params)
        out = jax.device_get(measure_batch(measure, vector, chunk))
        parts.append(jax.tree.map(lambda a, n=stop - start: np.asarray(a)[:n], out))
        if progress is not None:
            progress(stop, count)
    return jax.tree.map(lambda *a: np.concatenate(a), *parts)


class Validation(NamedTuple):
    """The result of :func:`validate`: one entry per sample.

    Attributes
    ----------
    gains : dict
        The gains validated.
    samples, seed : int
    parameters : dict of str to (n,) array
        The drawn values of the varied parameters.
    cost : (n,) array
        The tuning objective (+inf for a diverged rollout).
    metrics : dict of str to (n,) array
        :data:`REPORTED_METRICS` (+inf where the event never occurred or the rollout
        diverged).
    diverged : (n,) bool array
    constraints : dict of str to float
        ``[tuning] constraints``: metric -> upper bound.
    meets : dict of str to (n,) bool array
        Whether each sample meets each constraint.
    distribution : dict
        The sampled distribution, ``{parameter: {"kind": ..., width: ...}}``.
    """

    gains: dict
    samples: int
    seed: int
    parameters: dict
    cost: np.ndarray
    metrics: dict
    diverged: np.ndarray
    constraints: dict
    meets: dict
    distribution: dict

    def summary(self) -> dict:
        """JSON-ready: percentiles (5, 50, 95 and max) of the cost and each metric, the
        divergence count, and the fraction of samples meeting each constraint (and all)."""
        out = {
            "samples": self.samples,
            "seed": self.seed,
            "gains": dict(self.gains),
            "distribution": self.distribution,
            "diverged": int(np.sum(self.diverged)),
            "cost": percentiles(self.cost),
            "metrics": {name: percentiles(v) for name, v in self.metrics.items()},
        }
        if self.constraints:
            every = np.all(np.stack(list(self.meets.values())), axis=0)
            out["constraints"] = {
                name: {"bound": bound, "fraction_met": float(np.mean(self.meets[name]))}
                for name, bound in self.constraints.items()
            }
            out["fraction_meeting_all"] = float(np.mean(every))
        return out


def percentiles(values: np.ndarray) -> dict:
    """``{"p5", "p50", "p95", "max"}`` of the samples, each a sample's own value (the
    inverted-CDF quantile: no interpolation, so an infinite tail stays +inf, not NaN)."""
    values = np.asarray(values, dtype=float)
    out = {
        f"p{q}": float(np.quantile(values, q / 100.0, method="inverted_cdf")) for q in PERCENTILES
    }
    out["max"] = float(np.max(values))
    return out


def check_count(value, what: str, minimum: int = 1, maximum: int = MAX_SAMPLES) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | np.integer)
        or not (minimum <= value <= maximum)
    ):
        raise ConfigError(
            f"{what} must be a whole number in [{minimum}, {maximum:,}], got {quoted(value)}"
        )
    return int(value)


def validate(
    scenario_or_gains_doc,
    gains: dict | None = None,
    *,
    samples: int = 1000,
    seed: int = 0,
    batch: int = DEFAULT_BATCH,
    source: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Validation:
    """Monte Carlo validation of gains over fresh draws of the ``[robust]`` distribution.

    Parameters
    ----------
    scenario_or_gains_doc : Scenario or dict
        A scenario, or a GAINS.json document. Its ``[robust]`` distribution is drawn, else
        its box ``vary`` uniformly, else every plant parameter uniform within +-10 %
        (:func:`default_marginals`).
    gains : dict, optional
        Gains to validate (any subset; the rest from the document or scenario).
    samples : int
        Parameter draws (held out: the module docstring's seed stream).
    seed : int
        The draws' seed (the second word of the validation stream).
    batch : int
        Draws per vmapped call (memory; the result does not depend on it).
    source : str, optional
        The file the gains document was read from, for messages and user modules.
    progress : callable, optional
        Called as ``progress(samples_done, samples)`` after each batch.

    Raises
    ------
    ConfigError
        Bad settings.
    """
    samples = check_count(samples, "samples")
    seed = check_count(seed, "seed", 0, 2**63 - 1)
    batch = check_count(batch, "batch")
    scenario = scenario_and_gains(scenario_or_gains_doc, "validate", source)
    if gains:
        scenario = scenario.replace(gains={**scenario.controller.gains, **gains})
    laws = marginals(scenario)
    names = list(laws)
    factors = factors_from_unit(unit_draws(samples, len(names), seed), laws)
    params = stacked_params(scenario, names, factors)
    measure, vector = sample_measure(scenario)
    out = measure_draws(measure, vector, params, samples, min(batch, samples), progress)
    constraints = dict(scenario.tuning.constraints)
    meets = {}
    if constraints:
        amounts = out["violations"]
        meets = {name: amounts[:, i] == 0.0 for i, name in enumerate(constraints)}
    nominal = scenario.plant.parameters()
    return Validation(
        gains=dict(scenario.controller.gains),
        samples=samples,
        seed=seed,
        parameters={n: getattr(nominal, n) * factors[:, j] for j, n in enumerate(names)},
        cost=out["cost"],
        metrics={name: out[name] for name in REPORTED_METRICS},
        diverged=out["diverged"],
        constraints=constraints,
        meets=meets,
        distribution={
            n: {"kind": law.kind, "std" if law.kind == "normal" else "rel": law.width}
            for n, law in laws.items()
        },
    )


def format_validation(summary: dict) -> str:
    """The summary as text: the cost's and metrics' percentiles, then the constraints."""
    spread = ", ".join(
        f"{n} normal(std {100 * d['std']:g} %)"
        if d["kind"] == "normal"
        else f"{n} uniform(+-{100 * d['rel']:g} %)"
        for n, d in summary["distribution"].items()
    )
    lines = [
        f"validated on {summary['samples']:,} held-out samples (seed {summary['seed']}) of "
        f"{spread}; {summary['diverged']:,} diverged",
        f"  {'':<20} {'p5':>12} {'p50':>12} {'p95':>12} {'max':>12}",
    ]
    rows = [("cost", summary["cost"]), *summary["metrics"].items()]
    for name, p in rows:
        lines.append(
            f"  {name:<20} " + " ".join(f"{p[k]:>12.6g}" for k in ("p5", "p50", "p95", "max"))
        )
    if "constraints" in summary:
        lines.append(
            f"  constraints met by {100 * summary['fraction_meeting_all']:.1f} % of the samples"
        )
        for name, entry in summary["constraints"].items():
            lines.append(f"    {name} <= {entry['bound']:g}: {100 * entry['fraction_met']:.1f} %")
    return "\n".join(lines)
