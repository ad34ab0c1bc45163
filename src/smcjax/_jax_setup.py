"""JAX settings smcjax relies on: float64 for simulation accuracy (docs/precision.md) and a
persistent compilation cache (docs/scaling.md, "Compile once").

``SMCJAX_X64=0`` in the environment leaves JAX's default (float32), for exploratory runs where
accuracy is not the point.

Compiled programs are kept on disk in ``$SMCJAX_CACHE_DIR`` (default
``$XDG_CACHE_HOME/smcjax``, else ``~/.cache/smcjax``; an empty value disables it), so a second
process running the same command loads them instead of compiling. A cache directory set for
JAX itself (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``) wins. A directory that cannot be
created or written is a warning, and the run goes on without the cache; an unreadable entry
is a warning from JAX, and that program is compiled again.
"""

import contextlib
import os
import tempfile
import warnings
from pathlib import Path

import jax
from jax._src import dispatch

if os.environ.get("SMCJAX_X64", "1") != "0":
    jax.config.update("jax_enable_x64", True)

# Every program is kept, the eager operations' too: a second process would otherwise spend a
# tenth of its wall time compiling small programs again (benchmarks/results/time_to_result.md).
CACHE_MIN_COMPILE_S = 0.0


def cache_dir() -> Path | None:
    """The persistent cache directory from the environment; None when disabled."""
    value = os.environ.get("SMCJAX_CACHE_DIR")
    if value is not None:
        return Path(value).expanduser() if value.strip() else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "smcjax"


def _writable(path: Path) -> str | None:
    """None if ``path`` is (made) a writable directory, else why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".probe-"):
            pass
    except OSError as err:
        return f"{type(err).__name__}: {err.strerror or err}"
    return None


def use_persistent_cache() -> Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_dir`; return the directory."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir:
        return None  # the user's own cache
    path = cache_dir()
    if path is None:
        return None
    problem = _writable(path)
    if problem is not None:
        warnings.warn(
            f"smcjax: compilation cache {str(path)!r} is not usable ({problem}); compiling "
            "without it (set SMCJAX_CACHE_DIR to another folder, or to '' to disable it)",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


use_persistent_cache()

_COMPILE_PHASES = (
    dispatch.JAXPR_TRACE_EVENT,
    dispatch.JAXPR_TO_MLIR_MODULE_EVENT,
    dispatch.BACKEND_COMPILE_EVENT,
)
_CACHE_HIT_EVENT = "/jax/compilation_cache/cache_hits"
_totals = {"compile_s": 0.0, "backend_compiles": 0, "cache_hits": 0}


def _on_duration(event: str, duration: float, **_) -> None:
    if event in _COMPILE_PHASES:
        _totals["compile_s"] += duration
    if event == dispatch.BACKEND_COMPILE_EVENT:
        _totals["backend_compiles"] += 1


def _on_event(event: str, **_) -> None:
    if event == _CACHE_HIT_EVENT:
        _totals["cache_hits"] += 1


jax.monitoring.register_event_duration_secs_listener(_on_duration)
jax.monitoring.register_event_listener(_on_event)


class CompileEvents:
    """What JAX compiled inside a :func:`compile_events` block (read while or after it)."""

    def __init__(self):
        self._start = dict(_totals)
        self._end = None

    def _delta(self, key):
        end = self._end if self._end is not None else _totals
        return end[key] - self._start[key]

    @property
    def compile_s(self) -> float:
        """Seconds spent tracing, lowering and compiling (or loading from the cache)."""
        return self._delta("compile_s")

    @property
    def cache_hits(self) -> int:
        """Programs loaded from the persistent cache instead of compiled."""
        return self._delta("cache_hits")

    @property
    def compilations(self) -> int:
        """Programs XLA compiled (not found in memory or in the persistent cache)."""
        return self._delta("backend_compiles") - self.cache_hits

    def summary(self) -> dict:
        return {
            "compile_s": self.compile_s,
            "compilations": self.compilations,
            "cache_hits": self.cache_hits,
        }


@contextlib.contextmanager
def compile_events():
    """Count JAX's compilations and persistent-cache hits, and their time, in a block."""
    events = CompileEvents()
    try:
        yield events
    finally:
        events._end = dict(_totals)
