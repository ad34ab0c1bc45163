"""The run summary: what a real-time run did, printed at its end and written next to its log.

The summary (schema ``smcjax.tank-run/1``) counts the steps, overruns, missed deadlines and
statuses, gives the lateness and the compute and I/O times as p50/p99/max, the final level,
and how the run ended: its exit reason and code (:data:`EXIT_OK`, :data:`EXIT_PROCESS_LOST`,
:data:`EXIT_TOO_SLOW`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._spec.files import write_text

#: Exit codes of a run: completed or stopped on request; the process lost, never reached or
#: not reached at the end; the loop (or the simulated rig) could not keep its period.
EXIT_OK = 0
EXIT_PROCESS_LOST = 3
EXIT_TOO_SLOW = 4


def percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan}
    array = np.asarray(values, dtype=np.float64)
    return {
        "p50": float(np.percentile(array, 50)),
        "p99": float(np.percentile(array, 99)),
        "max": float(array.max()),
    }


@dataclass
class RunSummary:
    """What a run did, printed at its end and written next to the log as JSON."""

    steps: int = 0
    overruns: int = 0
    missed: int = 0
    status_counts: dict[str, int] = field(default_factory=dict)
    lateness_s: dict[str, float] = field(default_factory=dict)
    compute_s: dict[str, float] = field(default_factory=dict)
    io_s: dict[str, float] = field(default_factory=dict)
    exit_reason: str = "completed"
    exit_code: int = EXIT_OK
    message: str = ""
    period_s: float = 0.0
    speed: float = 1.0
    io: str = ""
    log: str = ""
    wall_s: float = 0.0
    final_level_cm: float = math.nan
    final_setpoint_cm: float = math.nan
    safe_stop_sent: bool = False

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (schema ``smcjax.tank-run/1``; non-finite numbers become null)."""

        def clean(value: Any) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, dict):
                return {key: clean(item) for key, item in value.items()}
            return value

        return clean(
            {
                "schema": "smcjax.tank-run/1",
                "io": self.io,
                "log": self.log,
                "period_s": self.period_s,
                "speed": self.speed,
                "steps": self.steps,
                "overruns": self.overruns,
                "missed_deadlines": self.missed,
                "lateness_s": self.lateness_s,
                "compute_s": self.compute_s,
                "io_s": self.io_s,
                "status_counts": self.status_counts,
                "final_level_cm": self.final_level_cm,
                "final_setpoint_cm": self.final_setpoint_cm,
                "wall_s": self.wall_s,
                "safe_stop_sent": self.safe_stop_sent,
                "exit_reason": self.exit_reason,
                "exit_code": self.exit_code,
                "message": self.message,
            }
        )

    def format(self) -> str:
        """A few lines for the terminal."""

        def ms(stats: dict[str, float], key: str, scale: float = 1e3) -> str:
            value = stats.get(key, math.nan)
            return "n/a" if not math.isfinite(value) else f"{value * scale:.3f}"

        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.status_counts.items())) or "none"
        valve = (
            "valve commanded closed"
            if self.safe_stop_sent
            else "the valve could NOT be commanded closed (process unreachable)"
        )
        lines = [
            f"tank run: {self.exit_reason} after {self.steps} steps "
            f"(period {self.period_s:g} s, speed {self.speed:g}, io {self.io})",
            f"  overruns {self.overruns}, missed deadlines {self.missed}; statuses: {counts}",
            f"  lateness p50 {ms(self.lateness_s, 'p50')} ms, p99 {ms(self.lateness_s, 'p99')} "
            f"ms, max {ms(self.lateness_s, 'max')} ms (process time)",
            f"  compute p50 {ms(self.compute_s, 'p50', 1e6)} us, p99 "
            f"{ms(self.compute_s, 'p99', 1e6)} us, max {ms(self.compute_s, 'max', 1e6)} us; "
            f"io p50 {ms(self.io_s, 'p50', 1e6)} us (wall time)",
            f"  final level {self.final_level_cm:.3f} cm, set-point "
            f"{self.final_setpoint_cm:.3f} cm; {valve}; log {self.log}",
        ]
        if self.message:
            lines.append(f"  {self.message}")
        return "\n".join(lines)


def summary_path_for(log_path: str | Path) -> Path:
    """``run.csv`` -> ``run.summary.json`` (next to the log)."""
    path = Path(log_path)
    return (
        path.with_name(path.stem + ".summary.json")
        if path.suffix
        else Path(f"{path}.summary.json")
    )


def write_summary(summary: RunSummary, path: str | Path) -> Path:
    """Write the summary as JSON (atomically: a failed write keeps the earlier file) and
    return the path."""
    return write_text(path, json.dumps(summary.to_dict(), indent=2) + "\n")
