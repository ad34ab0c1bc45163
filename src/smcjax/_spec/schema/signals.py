"""``[reference]`` and ``[disturbance]``: a signal's kind and its fields, with defaults.

One definition of every signal's fields and defaults, read by the core (``smcjax._sim.build``)
and the NumPy bridge alike.
"""

import dataclasses

from ..errors import ConfigError
from .values import MAX_MAGNITUDE, check_keys, choice, physical

REFERENCE_FIELDS = {
    "constant": {"value": 0.0},
    "step": {"initial": 0.0, "final": 1.0, "time": 0.0},
    "sine": {"amplitude": 1.0, "omega": 1.0, "offset": 0.0},
}
DISTURBANCE_FIELDS = {
    "none": {},
    "constant": {"value": 0.0},
    "sine": {"amplitude": 1.0, "omega": 1.0},
    "pulse": {"area": 1.0, "start": 0.0, "width": 0.01},
    "sum": {"terms": []},
}


@dataclasses.dataclass(frozen=True)
class SignalSpec:
    kind: str
    fields: dict

    def to_dict(self) -> dict:
        if self.kind == "sum":
            return {"kind": "sum", "terms": [term.to_dict() for term in self.fields["terms"]]}
        return {"kind": self.kind, **self.fields}


def parse_signal(table: dict, where: str, kinds: dict, default_kind: str) -> SignalSpec:
    kind = choice(table.get("kind", default_kind), tuple(kinds), f"{where} kind")
    defaults = kinds[kind]
    check_keys(table, ("kind", *defaults), where)
    if kind == "sum":
        terms = table.get("terms", [])
        if not isinstance(terms, list) or not all(isinstance(t, dict) for t in terms):
            raise ConfigError(f"[{where}] terms must be a list of tables")
        nested = {k: v for k, v in kinds.items() if k != "sum"}
        return SignalSpec(
            "sum", {"terms": tuple(parse_signal(t, where, nested, "none") for t in terms)}
        )
    fields = {
        key: physical(table.get(key, value), f"{where}.{key}") for key, value in defaults.items()
    }
    if kind == "sine":
        # The reference's second derivative is amplitude omega^2: keep it finite.
        peak = abs(fields["amplitude"]) * max(1.0, fields["omega"] ** 2)
        if not peak <= MAX_MAGNITUDE:
            raise ConfigError(
                f"{where}: amplitude * omega^2 = {peak:.4g} is beyond |x| <= {MAX_MAGNITUDE:g}"
            )
    if kind == "pulse" and fields["width"] <= 0:
        raise ConfigError(f"{where}.width must be positive, got {fields['width']}")
    return SignalSpec(kind, fields)


def reference_levels(reference: SignalSpec) -> list[float]:
    """The lowest and highest values a reference takes."""
    f = reference.fields
    if reference.kind == "constant":
        return [f["value"]]
    if reference.kind == "step":
        return [f["initial"], f["final"]]
    return [f["offset"] - abs(f["amplitude"]), f["offset"] + abs(f["amplitude"])]


def check_pulse_width(spec: SignalSpec, dt: float) -> None:
    if spec.kind == "sum":
        for term in spec.fields["terms"]:
            check_pulse_width(term, dt)
    elif spec.kind == "pulse" and spec.fields["width"] < dt:
        raise ConfigError(
            f"disturbance pulse width {spec.fields['width']} s is shorter than dt = {dt} s; "
            "a fixed-step solver would miss it"
        )
