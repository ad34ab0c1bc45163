"""Helpers shared by the commands: trace CSV, metric tables, JSON, and the checks of output
paths and numeric arguments that run before any work starts.

Every output is written by :mod:`smcjax._spec.files`: a file atomically (a failed command
leaves the earlier file intact), written through symlinks; a character device or a FIFO
streamed to, never replaced; ``-`` to standard output, with the command's report then on
standard error (:func:`report_stream`).
"""

import argparse
import csv
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .._spec.errors import ConfigError
from .._spec.files import (
    STDOUT,
    STREAMED_KINDS,
    atomic_write,
    is_stdout,
    output_kind,
    resolve,
    same_file,
    write_text,
)

# Figure formats matplotlib's Agg/vector backends write (FigureCanvasBase.filetypes), listed
# here so that a bad --plot suffix is refused before any work without importing matplotlib;
# tests/core/test_output_paths.py checks the list against matplotlib's.
FIGURE_FORMATS = (
    "eps", "gif", "jpeg", "jpg", "pdf", "pgf", "png", "ps", "raw", "rgba", "svg", "svgz", "tif",
    "tiff", "webp",
)  # fmt: skip
# The largest seed: jax.random.PRNGKey keeps 32 bits of it, so larger ones would alias.
MAX_SEED = 2**32 - 1


def to_python(value):
    """JSON-safe Python value: NaN and infinities become None."""
    if isinstance(value, dict):
        return {k: to_python(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_python(v) for v in value]
    arr = np.asarray(value)
    if arr.ndim:
        return [to_python(v) for v in arr.tolist()]
    item = arr.item()
    if isinstance(item, bool):
        return item
    if isinstance(item, float) and not math.isfinite(item):
        return None
    return item


def metrics_dict(metrics: dict) -> dict:
    out = {}
    for name, value in metrics.items():
        v = np.asarray(value).item()
        if name in ("diverged",):
            v = bool(v)
        elif name == "near_singular_steps":
            v = int(v)
        out[name] = v
    return out


# Rows between two progress reports of write_trace_csv.
TRACE_PROGRESS_ROWS = 20_000


def write_trace_csv(path, system, solution, progress=None) -> None:
    """One row per grid point: t, the plant's state names, u, e, s, y_d, then the
    controller's state (its ``state_names``: ``I``, the PID-type laws' integral; ``v``,
    the super-twisting law's), the actuator's output ``u_actuator`` and the estimator's
    state (its ``state_names``) where the loop has them (``system``: the
    :class:`smcjax.ClosedLoop` that gave ``solution``).

    ``progress``, optional: called as ``progress(rows_written, rows)`` every
    :data:`TRACE_PROGRESS_ROWS` rows and at the end (a 10^7-step trace takes minutes).
    """
    columns = [
        np.asarray(solution.ts),
        *np.asarray(solution.states).T,
        np.asarray(solution.u),
        np.asarray(solution.e),
        np.asarray(solution.s),
        np.asarray(solution.reference),
        *np.asarray(solution.controller_state).T,
        *np.asarray(solution.actuator_state).T,
        *np.asarray(solution.estimator_state).T,
    ]
    actuator = ["u_actuator"] * np.asarray(solution.actuator_state).shape[1]
    estimator = () if system.estimator is None else system.estimator.state_names
    header = ["t", *system.plant.state_names, "u", "e", "s", "y_d"]
    header += [*system.controller.state_names, *actuator, *estimator]
    with atomic_write(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        rows = len(columns[0])
        for index, row in enumerate(zip(*columns, strict=True), 1):
            writer.writerow([repr(float(v)) for v in row])
            if progress is not None and (index % TRACE_PROGRESS_ROWS == 0 or index == rows):
                progress(index, rows)


def format_metrics(metrics: dict) -> str:
    lines = []
    width = max(len(k) for k in metrics)
    for name, value in metrics.items():
        if isinstance(value, float):
            text = f"{value:.6g}"
        else:
            text = str(value)
        lines.append(f"{name:<{width}}  {text}")
    return "\n".join(lines)


def print_json(data, file=None) -> None:
    """``data`` as one line of strict JSON (NaN and infinities as null) on ``file``: what
    ``--json`` prints, the only thing on stdout (on stderr, the report's stream, when an
    output is ``-`` and stdout carries it)."""
    print(json.dumps(to_python(data)), file=file)


def warn(message: str) -> None:
    """One warning line on stderr (stdout keeps the result)."""
    print(f"smcjax: warning: {message}", file=sys.stderr)


def dump_json(data, path=None) -> str:
    text = json.dumps(to_python(data), indent=2)
    if path is not None:
        write_text(path, text + "\n")
    return text


def _quoted(path) -> str:
    """A path for an error line, cut so that a huge argument does not make a huge line."""
    text = str(path)
    return repr(text if len(text) <= 200 else text[:200] + "...")


def _probe_folder(folder: Path, option: str, path) -> None:
    """Refuse ``folder`` unless a file can be created in it (or in the ancestor that exists,
    where the missing folders will be made): the only test that also holds for root,
    read-only mounts and pseudo file systems such as /proc."""
    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(f"{option} {_quoted(path)}: {_quoted(existing)} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        raise ConfigError(
            f"{option} {_quoted(path)}: cannot write in folder {_quoted(existing)} "
            f"({err.strerror or err})"
        ) from None


def _checked(check):
    """Run a path check; the operating system's refusals of the name itself (too long, a NUL
    byte, ...) become one-line errors too."""

    def wrapper(path, option, **kwargs):
        try:
            return check(path, option, **kwargs)
        except (OSError, ValueError) as err:
            if isinstance(err, ConfigError):
                raise
            reason = getattr(err, "strerror", None) or str(err)
            raise ConfigError(f"{option} {_quoted(path)}: {reason}") from None

    wrapper.__doc__ = check.__doc__
    return wrapper


@_checked
def check_output_file(path, option: str, *, formats: tuple | None = None) -> Path:
    """Check, before any work, that ``path`` can be written; return it.

    Accepted: a new or existing writable file (symlinks followed: the temporary file of the
    atomic write goes beside the file the link resolves to, so that folder is the one
    checked), a character device or a FIFO (streamed to, never replaced) and ``-`` (standard
    output). Refused with :class:`ConfigError`: an empty path, a folder, a block device or a
    socket, a file that cannot be written, a folder that cannot be written or created, a name
    the operating system refuses (a symlink loop, too long, ...), and (given ``formats``) a
    suffix not in ``formats``; a stream without a suffix takes PNG. What only fails at the
    end (a full disk) is reported by the atomic write, which keeps the earlier file.
    """
    if path is None:
        return None
    if not str(path).strip():
        raise ConfigError(f"{option} must name a file, got an empty path")
    kind = output_kind(path)
    if kind == "folder":
        raise ConfigError(f"{option} {_quoted(path)} is a folder; give a file name")
    streamed = kind == "stdout" or kind in STREAMED_KINDS
    if not streamed and kind not in ("file", "missing"):
        raise ConfigError(
            f"{option} {_quoted(path)} is a {kind}; give a file, a character device, a FIFO "
            f"or {STDOUT} (standard output)"
        )
    if formats is not None:
        suffix = Path(path).suffix.lower().lstrip(".")
        if suffix not in formats and not (streamed and not suffix):
            raise ConfigError(
                f"{option} {_quoted(path)}: unsupported figure format {suffix or '(none)'!r};"
                f" valid: {', '.join(formats)}"
            )
    if not streamed:
        target = resolve(path)
        if kind == "file":  # one that open(path, "w") could not write is not replaced either
            os.close(os.open(target, os.O_WRONLY))
        _probe_folder(target.parent, option, path)
    return Path(path)


@_checked
def check_output_folder(path, option: str) -> Path:
    """Check, before any work, that ``path`` is (or can be made) a writable folder."""
    if not str(path).strip():
        raise ConfigError(f"{option} must name a folder, got an empty path")
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise ConfigError(f"{option} {_quoted(path)} is an existing file; give a folder")
    _probe_folder(target, option, path)
    return target


def check_paths(inputs: dict, outputs: dict) -> None:
    """Refuse, before any work, an output that names an input and two outputs naming one file.

    Parameters
    ----------
    inputs, outputs : dict
        What each path is (``"scenario"``, ``"--out"``, ...) -> the path, or None where not
        given.

    Raises
    ------
    ConfigError
        An output is one of the inputs (:func:`~smcjax._spec.files.same_file`: resolved
        symlinks, hard links, any spelling of the path), so that writing it would replace what
        the command reads; or two outputs name one file, so that the second write would
        replace the first (a character device such as /dev/null may take several).
    """
    written = [(option, path) for option, path in outputs.items() if path is not None]
    for option, path in written:
        if is_stdout(path):
            continue
        for what, source in inputs.items():
            if source is not None and same_file(path, source):
                raise ConfigError(
                    f"{option} {_quoted(path)} is the {what} {_quoted(source)}: writing it "
                    "would replace the input; give another file"
                )
    for index, (option, path) in enumerate(written):
        for other, earlier in written[:index]:
            if same_file(path, earlier) and _kind(path) != "character device":
                raise ConfigError(f"{other} and {option} name the same file {_quoted(path)}")


def _kind(path) -> str:
    try:
        return output_kind(path)
    except (OSError, ValueError):
        return "missing"


def report_stream(*outputs):
    """Where a command prints its report: standard error when one of its ``outputs`` is ``-``
    (standard output), so that the report never mixes with the output; else standard output."""
    return sys.stderr if any(is_stdout(path) for path in outputs) else sys.stdout


def bounded_int(minimum: int, maximum: int):
    """An argparse ``type``: a whole number in [minimum, maximum] (usage error, exit 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number, got {text[:40]!r}"
            ) from None
        if not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(
                f"must be between {minimum:,} and {maximum:,}, got {text[:40]}"
            )
        return value

    parse.__name__ = "whole number"
    return parse
