"""``[robust]``: the grid of parameter variations and disturbances a robust cost runs over, and
the parameter distribution that ``smcjax validate`` and ``smcjax sensitivity`` sample.

``distribution = { m = { kind = "normal", std = 0.05 }, l = { kind = "uniform", rel = 0.1 } }``
gives each named plant parameter a distribution relative to its nominal value p0:

- ``normal``: ``p = p0 (1 + std z)``, z standard normal (``std`` the relative standard
  deviation, a fraction in (0, 1); untruncated, so a wide one can draw a non-physical value);
- ``uniform``: ``p`` uniform in ``[p0 (1 - rel), p0 (1 + rel)]`` (``rel`` the relative
  half-width, a fraction in (0, 1), as ``vary`` writes the box).
"""

from ..errors import ConfigError
from ..text import quoted
from .signals import DISTURBANCE_FIELDS, check_pulse_width, parse_signal
from .values import check_keys, choice, number, whole_number

ROBUST_KEYS = (
    "vary",
    "method",
    "samples",
    "seed",
    "disturbances",
    "aggregate",
    "cvar_level",
    "distribution",
)
GRID_METHODS = ("corners", "lhs")
AGGREGATES = ("mean", "worst", "cvar")
MAX_CORNER_PARAMETERS = 12
# Each distribution kind and its one (relative) width setting.
DISTRIBUTION_KINDS = {"normal": "std", "uniform": "rel"}


def _unknown_parameters(names, nominal, plant, where: str) -> None:
    unknown = sorted(map(str, set(names) - set(nominal._fields)))
    if unknown:
        raise ConfigError(
            f"unknown {quoted(plant.name)[1:-1]} parameter "
            f"{quoted(', '.join(map(repr, unknown)))[1:-1]} in [robust] {where}; "
            f"valid: {', '.join(nominal._fields)}"
        )


def parse_distribution(table, plant) -> dict:
    """``[robust] distribution``: ``{parameter: {"kind": kind, width: fraction}}`` (module
    docstring), the parameters in the plant's order."""
    if not isinstance(table, dict) or not table:
        raise ConfigError(
            "[robust] distribution must be a non-empty table of parameter distributions, "
            "e.g. { m = { kind = 'normal', std = 0.05 } }"
        )
    nominal = plant.parameters()
    _unknown_parameters(table, nominal, plant, "distribution")
    kinds = ", ".join(f"{kind} ({width} = ...)" for kind, width in DISTRIBUTION_KINDS.items())
    out = {}
    for name in nominal._fields:
        if name not in table:
            continue
        where = f"robust.distribution.{name}"
        entry = table[name]
        if not isinstance(entry, dict) or "kind" not in entry:
            raise ConfigError(
                f"{where} must be a table with a kind, e.g. {{ kind = 'normal', std = 0.05 }}; "
                f"kinds: {kinds}"
            )
        kind = choice(entry["kind"], tuple(DISTRIBUTION_KINDS), f"{where} kind")
        width = DISTRIBUTION_KINDS[kind]
        check_keys(entry, ("kind", width), where, required=(width,))
        fraction = number(entry[width], f"{where}.{width}")
        if not 0.0 < fraction < 1.0:
            raise ConfigError(
                f"{where}.{width} must be a fraction in (0, 1) of the nominal {name} "
                f"(0.05 means 5 %), got {fraction}"
            )
        if getattr(nominal, name) == 0.0:
            raise ConfigError(
                f"{where}: the nominal {name} is 0, which a relative distribution leaves at 0"
            )
        out[name] = {"kind": kind, width: fraction}
    return out


def parse_robust(table: dict, plant, simulation) -> dict:
    """Validate a ``[robust]`` table; return it fully resolved (``{}`` for no table).

    ``plant`` names the valid parameters and gives their nominal values; ``simulation.dt``
    bounds the width of pulse disturbances, as for ``[disturbance]``.
    """
    if not table:
        return {}
    check_keys(table, ROBUST_KEYS, "robust")
    nominal = plant.parameters()
    vary = table.get("vary", {})
    if not isinstance(vary, dict):
        raise ConfigError("[robust] vary must be a table of relative variations, e.g. { m = 0.1 }")
    _unknown_parameters(vary, nominal, plant, "vary")
    resolved_vary = {}
    for name, value in vary.items():
        fraction = number(value, f"robust.vary.{name}")
        if not 0.0 < fraction < 1.0:
            raise ConfigError(
                f"robust.vary.{name} must be a fraction in (0, 1) (0.1 means +-10 %), got {value}"
            )
        if getattr(nominal, name) == 0.0:
            raise ConfigError(
                f"robust.vary.{name}: the nominal {name} is 0, which a relative variation "
                "leaves at 0"
            )
        resolved_vary[name] = fraction

    method = choice(
        table.get("method", "lhs" if "samples" in table else "corners"),
        GRID_METHODS,
        "robust method",
    )
    out = {"vary": resolved_vary, "method": method}
    if method == "lhs":
        if "samples" not in table:
            raise ConfigError("robust method 'lhs' needs samples = N")
        if not resolved_vary:
            raise ConfigError(
                "robust method 'lhs' needs parameters to vary, e.g. vary = { m = 0.1 }"
            )
        out["samples"] = whole_number(table["samples"], "robust.samples", 1)
        out["seed"] = whole_number(table.get("seed", 0), "robust.seed", 0)
    else:
        for key in ("samples", "seed"):
            if key in table:
                raise ConfigError(f"robust.{key} is a setting of method 'lhs' only")
        if len(resolved_vary) > MAX_CORNER_PARAMETERS:
            raise ConfigError(
                f"robust: {len(resolved_vary)} varied parameters make "
                f"{2 ** len(resolved_vary)} corners; use method = 'lhs' with samples = N"
            )

    if "disturbances" in table:
        variants = table["disturbances"]
        if not isinstance(variants, list) or not variants:
            raise ConfigError("[robust] disturbances must be a non-empty list of tables")
        specs = []
        for i, variant in enumerate(variants):
            if not isinstance(variant, dict):
                raise ConfigError(f"robust.disturbances[{i}] must be a table")
            spec = parse_signal(variant, f"robust.disturbances[{i}]", DISTURBANCE_FIELDS, "none")
            check_pulse_width(spec, simulation.dt)
            specs.append(spec.to_dict())
        out["disturbances"] = specs
    elif not resolved_vary and "distribution" not in table:
        raise ConfigError(
            "[robust] needs parameters to vary (vary = { m = 0.1 }), a list of disturbances "
            "or a distribution"
        )

    out["aggregate"] = choice(table.get("aggregate", "worst"), AGGREGATES, "robust aggregate")
    if out["aggregate"] == "cvar":
        level = number(table.get("cvar_level", 0.9), "robust.cvar_level")
        if not 0.0 < level < 1.0:
            raise ConfigError(f"robust.cvar_level must be in (0, 1), got {level}")
        out["cvar_level"] = level
    elif "cvar_level" in table:
        raise ConfigError("robust.cvar_level is a setting of aggregate 'cvar' only")
    if "distribution" in table:
        out["distribution"] = parse_distribution(table["distribution"], plant)
    return out
