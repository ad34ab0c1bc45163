"""Logged runs: :class:`ExperimentLog` and :func:`read_log` (docs/identify.md, "The log").

A log is three columns of a CSV file, time, the input held from each sample and the measured
output; the two logs smcjax writes (``tank run`` and ``simulate``) are recognised by their
column names. NumPy only: reading a log needs no JAX.
"""

import csv
import dataclasses
import io
import math

import numpy as np

from .._spec.errors import ConfigError
from .._spec.files import read_input

#: The columns of the two logs smcjax writes: ``tank run`` and ``simulate``.
TANK_LOG_COLUMNS = ("t_actual_s", "u_cmd_cm3s", "level_cm")
TRACE_COLUMNS = ("t", "u")


@dataclasses.dataclass(frozen=True)
class ExperimentLog:
    """A logged run: sample times, the input held from each sample, the measured output.

    Attributes
    ----------
    t, u, y : (N,) float arrays
        Strictly increasing times [s], the input applied from t_k to t_{k+1}, the output
        measured at t_k.
    columns : tuple of str
        The time, input and output column names read.
    kind : str
        ``"tank run"``, ``"simulate"`` or ``"columns"`` (named by the caller).
    source : str
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    columns: tuple
    kind: str
    source: str = "log"

    def __len__(self) -> int:
        return int(self.t.size)


def read_log(path, *, time=None, input=None, output=None, output_state=None) -> ExperimentLog:
    """Read a logged run from a CSV file.

    Parameters
    ----------
    path : str or Path
        A ``smcjax tank run`` log (``t_actual_s``, ``u_cmd_cm3s``, ``level_cm``; a closing
        ``safe_stop`` row, which measures nothing, is dropped), a ``smcjax simulate`` trace
        (``t``, ``u`` and the state column ``output_state``), or any CSV with the columns
        named by ``time``, ``input`` and ``output``.
    time, input, output : str, optional
        Column names; each one given overrides the detected one.
    output_state : str, optional
        The state column of a ``simulate`` trace that the plant's output measures.

    Raises
    ------
    ConfigError
        Unreadable file, not a regular file (a FIFO or a device: refused before it is
        opened, since reading it could block), missing or non-numeric columns, NaN or
        infinite values (the line is named), time not strictly increasing, fewer than two
        samples.
    """
    source = str(path)
    try:
        rows = list(csv.reader(io.StringIO(read_input(path, "log").decode("utf-8"), newline="")))
    except OSError as err:
        raise ConfigError(f"cannot read log {source!r}: {err.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"log {source!r} is not a text CSV file") from None
    if not rows:
        raise ConfigError(f"log {source!r} is empty")
    header = [name.strip() for name in rows[0]]
    body = rows[1:]
    if all(name in header for name in TANK_LOG_COLUMNS):
        kind, detected = "tank run", TANK_LOG_COLUMNS
        if "status" in header and body:
            status = header.index("status")
            if len(body[-1]) > status and body[-1][status].strip() == "safe_stop":
                body = body[:-1]
    elif all(name in header for name in TRACE_COLUMNS) and output_state in header:
        kind, detected = "simulate", ("t", "u", output_state)
    else:
        kind, detected = "columns", (None, None, None)
    named = (time, input, output)
    columns = tuple(given or found for given, found in zip(named, detected, strict=True))
    if None in columns:
        missing = [
            opt
            for opt, col in zip(("--time", "--input", "--output"), columns, strict=True)
            if not col
        ]
        raise ConfigError(
            f"log {source!r} is neither a `tank run` log nor a `simulate` trace of this plant; "
            f"name its columns with {', '.join(missing)} (columns: {', '.join(header)})"
        )
    for option, column in zip(("time", "input", "output"), columns, strict=True):
        if column not in header:
            raise ConfigError(
                f"log {source!r} has no {option} column {column!r}; columns: {', '.join(header)}"
            )
    values = []
    for column in columns:
        index = header.index(column)
        series = np.empty(len(body))
        for row_number, row in enumerate(body):
            line = row_number + 2
            text = row[index].strip() if index < len(row) else ""
            try:
                value = float(text)
            except ValueError:
                raise ConfigError(
                    f"log {source!r} line {line}: column {column!r} is not a number: {text!r}"
                ) from None
            if not math.isfinite(value):
                raise ConfigError(
                    f"log {source!r} line {line}: column {column!r} is {text} (NaN or "
                    "infinite); cut the log to the rows that measured the plant"
                )
            series[row_number] = value
        values.append(series)
    t, u, y = values
    if t.size < 2:
        raise ConfigError(f"log {source!r} has {t.size} sample(s); a fit needs at least 2")
    steps = np.diff(t)
    if not np.all(steps > 0):
        line = int(np.argmax(~(steps > 0))) + 3
        raise ConfigError(
            f"log {source!r} line {line}: time {columns[0]!r} does not increase "
            f"({t[line - 3]:g} s then {t[line - 2]:g} s)"
        )
    return ExperimentLog(t=t, u=u, y=y, columns=columns, kind=kind, source=source)
