"""GAINS.json (and REFINED.json): tuned gains with the resolved scenario they were tuned on,
the one document ``tune`` and ``refine`` write and ``simulate --gains``, ``refine`` and the
tank bridge read (docs/scenario.md, docs/tank-bridge.md)."""

from pathlib import Path

from .. import registry
from ..errors import ConfigError
from ..text import cut, quoted
from ..user_code import module_beside
from .constraints import check_feasibility_fields
from .read import read_json
from .scenario import (
    ESTIMATOR_PREFIX,
    Scenario,
    check_gain_names,
    check_gain_values,
    scenario_from_dict,
)

GAINS_SCHEMA = "smcjax.gains/1"


def gains_document(scenario: Scenario, gains: dict, **fields) -> dict:
    """The GAINS.json document (schema :data:`GAINS_SCHEMA`) of ``gains`` tuned on ``scenario``:
    the schema, then ``scenario`` (resolved, with these gains), ``controller``, ``gains`` and
    the run's other ``fields`` in the order given."""
    head = {"schema": GAINS_SCHEMA}
    if "smcjax_version" in fields:
        head["smcjax_version"] = fields.pop("smcjax_version")
    if scenario.source is not None:
        # Where a "module:attribute" plant or controller of the scenario was found: refine
        # looks there when the module is not beside the gains file (scenario_from_gains_document).
        head["scenario_file"] = str(Path(scenario.source).resolve())
    # Tuned estimator parameters (estimator.<name>) are the scenario's [estimator] values,
    # recorded apart from the law's gains, which every reader checks against the law.
    tuned = {k: v for k, v in gains.items() if k.startswith(ESTIMATOR_PREFIX)}
    estimator = {"estimator": {k[len(ESTIMATOR_PREFIX) :]: v for k, v in tuned.items()}}
    return {
        **head,
        "scenario": scenario.replace(gains=gains).to_dict(),
        "controller": scenario.controller.name,
        "gains": {k: v for k, v in gains.items() if k not in tuned},
        **(estimator if tuned else {}),
        **fields,
    }


def _user_module_base(data: dict, recorded: str | None) -> str | None:
    """``recorded`` (a scenario file's path) if its folder holds the module of every
    ``"module:attribute"`` name of the scenario's plant and controller, else None."""
    if recorded is None:
        return None
    names = [
        table.get("name")
        for table in (data.get("plant"), data.get("controller"))
        if isinstance(table, dict)
    ]
    specs = [n for n in names if isinstance(n, str) and ":" in n]
    folder = Path(recorded).parent
    found = specs and all(module_beside(spec, folder) is not None for spec in specs)
    return recorded if found else None


def check_gains_envelope(document, source: str) -> dict:
    """A gains document: a JSON object of schema :data:`GAINS_SCHEMA`."""
    if not isinstance(document, dict):
        raise ConfigError(
            f"{source}: has schema None (a JSON {type(document).__name__}, not an object); "
            f"expected {GAINS_SCHEMA!r}"
        )
    schema = document.get("schema")
    if schema != GAINS_SCHEMA:
        shown = "missing" if schema is None else quoted(schema)
        raise ConfigError(f"{source}: has schema {shown}; expected {GAINS_SCHEMA!r}")
    check_feasibility_fields(document, source)
    return document


def read_gains_document(path) -> dict:
    """Read a GAINS.json (or REFINED.json): UTF-8 JSON of schema :data:`GAINS_SCHEMA`."""
    document = read_json(path, "gains file", f" of schema {GAINS_SCHEMA!r}")
    return check_gains_envelope(document, cut(str(path)))


def document_gains(document: dict, info: registry.ControllerInfo, source: str) -> dict:
    """The document's ``gains``, validated against the controller it is applied to.

    One rule for every reader (``simulate --gains``, ``refine``, ``tank run``): a gains file
    names each gain of its controller, finite, positive gains > 0 and the others >= 0.
    """
    controller = document.get("controller", info.name)
    if controller != info.name:
        raise ConfigError(
            f"{source}: the gains file is for controller {quoted(controller)}, the scenario "
            f"uses {quoted(info.name)}"
        )
    gains = document.get("gains")
    check_gain_names(info, gains, f"{source}: ")
    return check_gain_values(info, gains, f"{source}: ")


def scenario_from_gains_document(document: dict, source: str) -> tuple[Scenario, dict]:
    """``(scenario with the document's gains, gains)`` of a gains document with a scenario.

    ``source`` names the document in messages. A ``"module:attribute"`` plant or controller
    is looked up beside the scenario file the gains were tuned from (``scenario_file``, when
    that folder still holds the module), else beside the gains file when ``source`` is its
    path, then on ``sys.path``.
    """
    shown = cut(str(source))
    data = document.get("scenario")
    if not isinstance(data, dict):
        raise ConfigError(
            f"{shown}: the gains document has no 'scenario'; refine needs the tuned scenario"
        )
    recorded = document.get("scenario_file")
    if recorded is not None and not isinstance(recorded, str):
        raise ConfigError(
            f"{shown}: 'scenario_file' must be a path (a string), got {quoted(recorded)}"
        )
    here = source if Path(source).is_file() else None
    scenario_base = _user_module_base(data, recorded)
    scenario = scenario_from_dict(data, source=scenario_base or here)
    gains = document_gains(document, scenario.controller.info, shown)
    return scenario.replace(gains=gains), gains
