"""Quoting user input in one-line error messages: every quote is cut, so that a huge value,
a deep structure or an object whose ``repr`` fails still gives one short line."""

from typing import Any

MAX_QUOTED = 80


def cut(text: str) -> str:
    """``text`` cut to :data:`MAX_QUOTED` characters."""
    return text if len(text) <= MAX_QUOTED else f"{text[: MAX_QUOTED - 3]}..."


def cut_lines(text: str, limit: int = 400) -> str:
    """``text`` on one line, at most ``limit`` characters."""
    text = " ".join(text.split())
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def quoted(value: Any) -> str:
    """``repr(value)``, cut to :data:`MAX_QUOTED` characters: error lines quote user input."""
    if isinstance(value, int) and value.bit_length() > 256:
        return f"<an integer of {value.bit_length()} bits>"
    if isinstance(value, list | dict) and len(value) > MAX_QUOTED:
        return f"<a {type(value).__name__} of {len(value)} items>"
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        return f"<a {type(value).__name__}>"
    return cut(text)
