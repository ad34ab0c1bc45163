"""``[tuning] objectives``: the two or three metrics a multi-objective tune minimises (JAX-free;
docs/scenario.md). PARETO.json is :mod:`.pareto`'s."""

from ..errors import ConfigError
from ..text import quoted
from .constraints import CONSTRAINT_METRICS

# The metrics that can be objectives: every metric of the trace that is better when smaller
# (the constrainable ones, smcjax._spec.schema.constraints).
PARETO_OBJECTIVES = CONSTRAINT_METRICS
MIN_OBJECTIVES, MAX_OBJECTIVES = 2, 3


def parse_objectives(value, where: str = "tuning.objectives") -> tuple:
    """Two or three distinct metric names of :data:`PARETO_OBJECTIVES`, in the order given."""
    valid = ", ".join(PARETO_OBJECTIVES)
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
        raise ConfigError(
            f"{where} must be a list of {MIN_OBJECTIVES} or {MAX_OBJECTIVES} metric names, got "
            f"{quoted(value)}; valid: {valid}"
        )
    unknown = [v for v in value if v not in PARETO_OBJECTIVES]
    if unknown:
        raise ConfigError(f"{where}: unknown objective {quoted(unknown[0])}; valid: {valid}")
    repeated = sorted({v for v in value if list(value).count(v) > 1})
    if repeated:
        raise ConfigError(f"{where} names {repeated[0]!r} more than once; valid: {valid}")
    if not MIN_OBJECTIVES <= len(value) <= MAX_OBJECTIVES:
        raise ConfigError(
            f"{where} needs {MIN_OBJECTIVES} or {MAX_OBJECTIVES} objectives, got {len(value)}; "
            f"valid: {valid}"
        )
    return tuple(value)


def parse_objective_list(text: str, where: str = "--pareto") -> tuple:
    """``--pareto ise,chattering``: :func:`parse_objectives` of a comma-separated list."""
    return parse_objectives([part.strip() for part in str(text).split(",")], where)
