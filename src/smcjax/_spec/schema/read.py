"""Reading the documents' files: UTF-8 text, TOML and JSON, each failure one line."""

import json
import tomllib

from ..errors import ConfigError
from ..files import read_input
from ..text import quoted

MAX_NESTING = 64


def read_text(path, what: str) -> str:
    """A regular file's text (:func:`~smcjax._spec.files.read_input`), which must be UTF-8."""
    source = quoted(str(path))
    try:
        data = read_input(path, what)
    except FileNotFoundError:
        raise ConfigError(f"cannot read {what} {source}: no such {what}") from None
    except OSError as err:
        raise ConfigError(f"cannot read {what} {source}: {err.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"cannot read {what} {source}: not UTF-8 text (byte 0x{data[err.start]:02x} at "
            f"offset {err.start}); save it as UTF-8"
        ) from None


def _depth(value, limit: int) -> int:
    """Nesting depth of lists and tables, counted without recursion."""
    stack, deepest = [(value, 1)], 0
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict | list):
            deepest = max(deepest, depth)
            if deepest > limit:
                return deepest
            children = node.values() if isinstance(node, dict) else node
            stack.extend((child, depth + 1) for child in children)
    return deepest


def check_nesting(data, what: str) -> None:
    if _depth(data, MAX_NESTING) > MAX_NESTING:
        raise ConfigError(f"{what} is nested more than {MAX_NESTING} levels deep")


def parse_toml(text: str, source: str) -> dict:
    shown = quoted(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"malformed TOML in {shown}: {str(err)[:200]}") from None
    except RecursionError:
        raise ConfigError(f"malformed TOML in {shown}: nested too deeply") from None
    except ValueError as err:  # an integer of more digits than Python converts
        raise ConfigError(f"malformed TOML in {shown}: {str(err)[:120]}") from None
    check_nesting(data, f"scenario {shown}")
    return data


def read_json(path, what: str, expected: str = ""):
    """A JSON document (``NaN`` and ``Infinity`` allowed; the validators refuse them).

    ``what`` names the document in messages, ``expected`` says what it should be (a schema).
    """
    source = quoted(str(path))
    text = read_text(path, what)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(
            f"{source}: not a JSON file: not valid JSON at line {err.lineno} column "
            f"{err.colno} ({err.msg}); expected a {what}{expected}"
        ) from None
    except RecursionError:
        raise ConfigError(f"{source}: the JSON is nested too deeply") from None
    except ValueError as err:
        raise ConfigError(f"{source}: not a JSON file we can read ({str(err)[:120]})") from None
    check_nesting(document, f"{what} {source}")
    return document
