"""The values of a document: keys, numbers, choices and names, each refusal one line naming
the key and, where there is a fixed set, the valid choices."""

import math

from ..errors import ConfigError
from ..text import quoted

# Physical quantities of a scenario (parameters, signal values, times) beyond this magnitude
# overflow the models' squares and products (1e200^2 = inf): no real plant needs them.
MAX_MAGNITUDE = 1e100


def check_keys(table: dict, allowed, where: str, required=()) -> None:
    unknown = sorted(map(str, set(table) - set(allowed)))
    if unknown:
        raise ConfigError(
            f"unknown key{'s' if len(unknown) > 1 else ''} "
            f"{quoted(', '.join(map(repr, unknown)))[1:-1]} in [{where}]; valid: "
            f"{', '.join(allowed)}"
        )
    missing = [key for key in required if key not in table]
    if missing:
        raise ConfigError(f"missing key {', '.join(map(repr, missing))} in [{where}]")


def number(value, where: str, *, limit: float | None = None) -> float:
    """A finite float (bools and strings refused); ``limit`` bounds its magnitude."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number, got {quoted(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise ConfigError(f"{where} must be finite, got {quoted(value)}") from None
    if not math.isfinite(result):
        raise ConfigError(f"{where} must be finite, got {result}")
    if limit is not None and abs(result) > limit:
        raise ConfigError(f"{where} = {result:.4g} is beyond the range |x| <= {limit:g}")
    return result


def physical(value, where: str) -> float:
    return number(value, where, limit=MAX_MAGNITUDE)


def choice(value, valid, what: str) -> str:
    if not isinstance(value, str) or value not in valid:
        raise ConfigError(f"unknown {what} {quoted(value)}; valid: {', '.join(valid)}")
    return value


def table_of(data: dict, name: str) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}] must be a table")
    return table


def names(value, where: str) -> list:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where} must be a list of names, got {quoted(value)}")
    return value


def whole_number(value, where: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{where} must be a whole number >= {minimum}, got {quoted(value)}")
    return value
