"""``[tuning] objectives`` and PARETO.json: the objectives of a multi-objective tune, its front
of non-dominated gains, and the pick of one point as a GAINS document (JAX-free: the core,
the command line and the bridge read them here; docs/scenario.md, docs/cli.md).

PARETO.json (schema :data:`PARETO_SCHEMA`)::

    {"schema": "smcjax.pareto/1", "smcjax_version": ..., "scenario": {...},
     "controller": "pid_smc", "objectives": ["ise", "chattering"],
     "scenario_point": {"ise": ..., "chattering": ...},
     "points": [{"gains": {...}, "objectives": {"ise": ..., "chattering": ...}}, ...], ...}

``scenario`` is the resolved scenario as a GAINS document embeds it, with the scenario's own
gains (``scenario_point`` are their objectives, the point the front's plot marks); each point
holds every gain of the controller. With ``[tuning] constraints`` each point also records its
total normalised ``violation`` and the document ``feasible`` (whether the front meets them).

Picking by weights
    ``--weights w_1,...,w_M`` picks the point minimising ``sum_k w_k (f_k - min_k) / (max_k -
    min_k)``, ``min_k`` and ``max_k`` the smallest and largest value of objective k over the
    front (an objective that does not vary over the front contributes 0): each objective is
    scaled to [0, 1] over the front, so the weights compare fractions of the front's range,
    whatever the objectives' units. Ties go to the lowest index (the points are sorted by the
    first objective).
"""

import math
from pathlib import Path

from ..errors import ConfigError
from ..text import cut, quoted
from .gains import GAINS_SCHEMA, document_gains, gains_document
from .objectives import MAX_OBJECTIVES as MAX_OBJECTIVES
from .objectives import MIN_OBJECTIVES as MIN_OBJECTIVES
from .objectives import PARETO_OBJECTIVES as PARETO_OBJECTIVES
from .objectives import parse_objective_list as parse_objective_list
from .objectives import parse_objectives
from .read import read_json
from .scenario import Scenario, scenario_from_dict

PARETO_SCHEMA = "smcjax.pareto/1"


def pareto_document(scenario: Scenario, objectives, points: list, **fields) -> dict:
    """The PARETO.json document (module docstring) of ``points`` (each ``{"gains",
    "objectives"}``) found on ``scenario`` for ``objectives``; ``fields`` follow the points."""
    head = {"schema": PARETO_SCHEMA}
    if "smcjax_version" in fields:
        head["smcjax_version"] = fields.pop("smcjax_version")
    if scenario.source is not None:  # as GAINS.json: where a user module was found
        head["scenario_file"] = str(Path(scenario.source).resolve())
    return {
        **head,
        "scenario": scenario.to_dict(),
        "controller": scenario.controller.name,
        "objectives": list(objectives),
        **({"scenario_point": fields.pop("scenario_point")} if "scenario_point" in fields else {}),
        "points": points,
        **fields,
    }


def _objective_values(entry, objectives, where: str) -> dict:
    if not isinstance(entry, dict) or set(entry) != set(objectives):
        raise ConfigError(
            f"{where} must give exactly the objectives {', '.join(objectives)}, got "
            f"{quoted(entry)}"
        )
    values = {}
    for name in objectives:
        value = entry[name]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}.{name} must be a number, got {quoted(value)}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{where}.{name} must be finite, got {quoted(value)}")
        values[name] = float(value)
    return values


def check_pareto_document(document, source: str) -> tuple[Scenario, dict]:
    """``(scenario, document)`` of a PARETO.json document, every part checked: its schema, the
    objectives (:func:`parse_objectives`), the scenario, and each point's gains (against the
    scenario's controller) and objectives (finite numbers)."""
    if not isinstance(document, dict):
        raise ConfigError(
            f"{source}: a JSON {type(document).__name__}, not an object; expected a Pareto "
            f"front of schema {PARETO_SCHEMA!r}"
        )
    schema = document.get("schema")
    if schema != PARETO_SCHEMA:
        shown = "missing" if schema is None else quoted(schema)
        hint = " (a GAINS document; `pareto pick` reads a front)" if schema == GAINS_SCHEMA else ""
        raise ConfigError(f"{source}: has schema {shown}{hint}; expected {PARETO_SCHEMA!r}")
    objectives = parse_objectives(document.get("objectives"), f"{source}: objectives")
    data = document.get("scenario")
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: has no 'scenario' (the scenario the front was tuned on)")
    recorded = document.get("scenario_file")
    if recorded is not None and not isinstance(recorded, str):
        raise ConfigError(f"{source}: 'scenario_file' must be a path, got {quoted(recorded)}")
    scenario = scenario_from_dict(data, source=recorded)
    points = document.get("points")
    if not isinstance(points, list) or not points:
        raise ConfigError(f"{source}: 'points' must be a non-empty list, got {quoted(points)}")
    info = scenario.controller.info
    if document.get("controller", info.name) != info.name:
        raise ConfigError(
            f"{source}: the front is for controller {quoted(document.get('controller'))}, "
            f"its scenario uses {quoted(info.name)}"
        )
    for i, point in enumerate(points):
        where = f"{source}: points[{i}]"
        if not isinstance(point, dict) or "gains" not in point or "objectives" not in point:
            raise ConfigError(f"{where} must be an object with 'gains' and 'objectives'")
        document_gains({"gains": point["gains"]}, info, where)
        _objective_values(point["objectives"], objectives, f"{where}.objectives")
    return scenario, document


def read_pareto_document(path) -> tuple[Scenario, dict]:
    """Read and check a PARETO.json (:func:`check_pareto_document`)."""
    document = read_json(path, "Pareto front", f" of schema {PARETO_SCHEMA!r}")
    return check_pareto_document(document, cut(str(path)))


def pick_index(document: dict, *, index=None, weights=None) -> int:
    """The point of a checked front given by ``index`` (0-based) or by ``weights`` (one
    non-negative number per objective, not all 0): the minimiser of the weighted sum of the
    objectives normalised over the front (module docstring)."""
    points, objectives = document["points"], document["objectives"]
    if (index is None) == (weights is None):
        raise ConfigError("pick a point with exactly one of --index K or --weights w1,w2[,w3]")
    if index is not None:
        if isinstance(index, bool) or not isinstance(index, int):
            raise ConfigError(f"--index must be a whole number, got {quoted(index)}")
        if not 0 <= index < len(points):
            raise ConfigError(
                f"--index {index} is out of range: the front has {len(points)} points, "
                f"valid: 0 .. {len(points) - 1}"
            )
        return index
    weights = list(weights)
    if len(weights) != len(objectives):
        raise ConfigError(
            f"--weights needs one weight per objective ({', '.join(objectives)}): "
            f"{len(objectives)} numbers, got {len(weights)}"
        )
    for name, weight in zip(objectives, weights, strict=True):
        if isinstance(weight, bool) or not isinstance(weight, int | float):
            raise ConfigError(f"--weights: the weight of {name} must be a number")
        if not math.isfinite(weight) or weight < 0:
            raise ConfigError(
                f"--weights: the weight of {name} must be finite and >= 0, got {weight!r}"
            )
    if not any(w > 0 for w in weights):
        raise ConfigError("--weights: at least one weight must be > 0")
    values = [[float(p["objectives"][name]) for name in objectives] for p in points]
    scores = []
    for row in values:
        score = 0.0
        for k, weight in enumerate(weights):
            column = [v[k] for v in values]
            low, high = min(column), max(column)
            if high > low:
                score += weight * (row[k] - low) / (high - low)
        scores.append(score)
    return min(range(len(points)), key=lambda i: (scores[i], i))


def parse_weights(text: str) -> list:
    """``--weights 1,0.2``: the numbers (one line for anything that is not one)."""
    weights = []
    for part in str(text).split(","):
        try:
            weights.append(float(part.strip()))
        except ValueError:
            raise ConfigError(
                f"--weights must be comma-separated numbers, e.g. 1,0.2; got {quoted(part)}"
            ) from None
    return weights


def picked_gains_document(
    scenario: Scenario, document: dict, index: int, source: str, **fields
) -> dict:
    """The GAINS document (schema ``smcjax.gains/1``) of point ``index`` of a checked front:
    its gains on the front's scenario, with the point's objectives and where it came from."""
    point = document["points"][index]
    gains = document_gains({"gains": point["gains"]}, scenario.controller.info, source)
    tuning = document.get("tuned")
    tuned = list(tuning) if isinstance(tuning, list) else list(scenario.tuning.names)
    extra = {}
    if "violation" in point and isinstance(point["violation"], int | float):
        extra = {"feasible": point["violation"] == 0}
    return gains_document(
        scenario,
        gains,
        **({"smcjax_version": fields.pop("smcjax_version")} if "smcjax_version" in fields else {}),
        tuned=tuned,
        **extra,
        pareto={
            "front": source,
            "index": index,
            "objectives": dict(point["objectives"]),
            **fields,
        },
    )
