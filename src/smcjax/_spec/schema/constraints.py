"""``[tuning] constraints``: upper bounds on the metrics of a rollout, and the report of which
hold and by how much (JAX-free: the schema, ``simulate``'s check and the GAINS document share
it; docs/scenario.md, docs/derivations.md "Constrained tuning").

Each constraint ``metric = bound`` asks ``metric <= bound`` of the tuned loop, on every
scenario of a ``[robust]`` grid and every noise realisation a cost averages over (the worst
case). Its violation is measured relative to the bound, ``max(value / bound - 1, 0)``, so that
constraints in seconds, newtons and counts add up to one dimensionless total; the bound must
therefore be positive. A time that never occurs within the horizon (a loop that never settles,
rises or reaches the boundary layer; the metric is NaN) violates its constraint by
``max(t1 / bound - 1, 0) + 1``: worse than any time the horizon can show, whatever the bound.
"""

import math

from ..errors import ConfigError
from ..text import quoted
from .values import MAX_MAGNITUDE, number

# Every metric of smcjax._sim.metrics.METRIC_NAMES that is better when smaller (so that an upper
# bound is a requirement): min_abs_g and lyapunov_fraction are better when larger and are left
# out. tests/schema/test_constraints.py checks the list against the metrics.
CONSTRAINT_METRICS = (
    "ise",
    "iae",
    "itae",
    "rise_time",
    "settling_time",
    "overshoot",
    "steady_state_error",
    "reaching_time",
    "chattering",
    "chattering_hf_power",
    "effort",
    "max_abs_u",
    "near_singular_steps",
)
# The times that are NaN when the event never occurs within the horizon.
EVENT_TIMES = ("rise_time", "settling_time", "reaching_time")


def parse_constraints(table) -> dict:
    """``[tuning] constraints``: ``{metric: bound}``, each bound a finite number > 0."""
    if not isinstance(table, dict):
        raise ConfigError(
            "[tuning] constraints must be a table of upper bounds, e.g. constraints = "
            "{ settling_time = 2.0, max_abs_u = 30.0 }"
        )
    unknown = sorted(map(str, set(table) - set(CONSTRAINT_METRICS)))
    if unknown:
        raise ConfigError(
            f"unknown constraint metric {quoted(', '.join(map(repr, unknown)))[1:-1]}; valid: "
            f"{', '.join(CONSTRAINT_METRICS)}"
        )
    parsed = {}
    for name in CONSTRAINT_METRICS:  # a fixed order: the metrics', not the file's
        if name not in table:
            continue
        bound = number(table[name], f"tuning.constraints.{name}", limit=MAX_MAGNITUDE)
        if not bound > 0:
            raise ConfigError(
                f"tuning.constraints.{name} must be > 0 (an upper bound; violations are "
                f"measured relative to it), got {bound:g}"
            )
        parsed[name] = bound
    return parsed


def violation(name: str, value: float, bound: float, t1: float) -> float:
    """The normalised violation of ``value <= bound`` (0 when it holds); a time of
    :data:`EVENT_TIMES` that never occurred (NaN or +inf) counts as ``max(t1 / bound - 1, 0) +
    1``, any other non-finite value as +inf. The same formula as
    :func:`smcjax._tuning.constraints.violations`."""
    if math.isnan(value) or math.isinf(value):
        return max(t1 / bound - 1.0, 0.0) + 1.0 if name in EVENT_TIMES else math.inf
    return max(value / bound - 1.0, 0.0)


def constraint_report(values: dict, bounds: dict, t1: float) -> dict:
    """Which constraints hold and by how much (JSON-ready).

    ``values`` are the worst-case metric values (NaN or inf: the event never occurred within
    the horizon); the report is ``{"feasible", "violation", "constraints": {metric: {"bound",
    "value", "margin", "holds", "violation"}}}``, ``margin = bound - value`` (>= 0 where it
    holds), ``value`` and ``margin`` None for an event that never occurred.
    """
    entries = {}
    for name, bound in bounds.items():
        value = float(values[name])
        never = math.isnan(value) or math.isinf(value)
        amount = violation(name, value, bound, t1)
        entries[name] = {
            "bound": bound,
            "value": None if never else value,
            "margin": None if never else bound - value,
            "holds": amount == 0.0,
            "violation": amount,
        }
    total = sum(entry["violation"] for entry in entries.values())
    return {
        "feasible": all(entry["holds"] for entry in entries.values()),
        "violation": total,
        "constraints": entries,
    }


def format_constraint_report(report: dict) -> list:
    """One line per constraint: ``settling_time  1.83 <= 2  holds, margin 0.17``."""
    entries = report["constraints"]
    width = max((len(name) for name in entries), default=0)
    lines = []
    for name, entry in entries.items():
        bound = entry["bound"]
        if entry["value"] is None:
            text = f"never within the horizon, bound {bound:.6g}  violated"
        else:
            sign = "<=" if entry["holds"] else ">"
            verdict = "holds" if entry["holds"] else "violated"
            text = (
                f"{entry['value']:.6g} {sign} {bound:.6g}  {verdict}, margin "
                f"{entry['margin']:.6g} ({100.0 * entry['margin'] / bound:.3g} %)"
            )
        lines.append(f"{name:<{width}}  {text}")
    return lines


def violated_names(report: dict) -> list:
    """The constraints that do not hold, with their values: ``["max_abs_u 28.1 > 0.1"]``."""
    out = []
    for name, entry in report["constraints"].items():
        if entry["holds"]:
            continue
        if entry["value"] is None:
            out.append(f"{name} never within the horizon (bound {entry['bound']:.6g})")
        else:
            out.append(f"{name} {entry['value']:.6g} > {entry['bound']:.6g}")
    return out


def infeasible_line(
    report: dict,
    what: str = "no particle of the swarm met the constraints; the least-violating gains",
) -> str:
    """The one line that says the constraints were not met, naming the violated ones."""
    return (
        f"infeasible: {what} are written, marked infeasible (violated: "
        f"{'; '.join(violated_names(report))}; total normalised violation "
        f"{report['violation']:.6g})"
    )


def check_feasibility_fields(document: dict, source: str) -> None:
    """A GAINS document's ``feasible`` (a bool) and ``constraints`` (the report), if present."""
    feasible = document.get("feasible")
    if "feasible" in document and not isinstance(feasible, bool):
        raise ConfigError(f"{source}: 'feasible' must be true or false, got {quoted(feasible)}")
    report = document.get("constraints")
    if "constraints" in document and not (
        isinstance(report, dict) and isinstance(report.get("constraints"), dict)
    ):
        raise ConfigError(
            f"{source}: 'constraints' must be the constraint report of the tuning run "
            f"(an object with 'constraints'), got {quoted(report)}"
        )


def infeasible_note(document: dict) -> str | None:
    """The warning a reader of an infeasible GAINS document prints, None for a feasible one."""
    if document.get("feasible", True):
        return None
    report = document.get("constraints") or {}
    names = [
        str(name)
        for name, entry in (report.get("constraints") or {}).items()
        if isinstance(entry, dict) and not entry.get("holds", True)
    ]
    which = f" ({', '.join(names)})" if names else ""
    return f"these gains are marked infeasible: they violate their [tuning] constraints{which}"
