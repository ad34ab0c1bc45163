"""The run summary: what a real-time run did, printed at its end and written next to its log.

The summary (schema ``smcjax.tank-run/1``) counts the steps, overruns, missed deadlines and
statuses, gives the lateness and the compute and I/O times as p50/p99/max, the final level,
how well the level tracked and how much the command moved (:class:`TrackingMetrics`), and
how the run ended: its exit reason and code (:data:`EXIT_OK`, :data:`EXIT_PROCESS_LOST`,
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

SCHEMA = "smcjax.tank-run/1"

#: Exit codes of a run: completed or stopped on request; the process lost, never reached or
#: not reached at the end; the loop (or the simulated rig) could not keep its period.
EXIT_OK = 0
EXIT_PROCESS_LOST = 3
EXIT_TOO_SLOW = 4


class TrackingMetrics:
    """The integral square error and the total variation of u, accumulated step by step.

    The definitions are the JAX core's (``ise`` and ``chattering`` of docs/metrics.md),
    applied to what the loop sees, its samples:

    * ISE = int e^2 dt, e = h_d - h, by the trapezoidal rule over the sample instants t_k
      (the core's weights: half an interval at each end, whole ones inside), with h_k the
      level the law used. An interval is counted only if both its samples had a level: a
      sensor fault or a lost process leaves a gap, and :attr:`ise_time` says how many
      seconds the ISE covers.
    * TV(u) = sum |u_k - u_{k-1}| over the inflows u_k [cm^3/s] the loop commanded, in the
      order sent (after limits and interlocks; steps that could not reach the process sent
      nothing and are not counted). The final safe stop is not part of the run.
    """

    __slots__ = ("ise", "ise_time", "tv_u", "_last_error", "_last_command")

    def __init__(self) -> None:
        self.ise = 0.0
        self.ise_time = 0.0
        self.tv_u = 0.0
        self._last_error: tuple[float, float] | None = None  # (t, e^2) of the last sample
        self._last_command: float | None = None

    def add_error(self, t: float, error: float) -> None:
        """The tracking error [cm] at the sample instant ``t`` [s] (NaN: no level, a gap)."""
        if not math.isfinite(error):
            self._last_error = None
            return
        square = error * error
        if self._last_error is not None:
            t_last, square_last = self._last_error
            self.ise += 0.5 * (t - t_last) * (square + square_last)
            self.ise_time += t - t_last
        self._last_error = (t, square)

    def add_command(self, inflow: float) -> None:
        """The inflow [cm^3/s] a step commanded."""
        if self._last_command is not None:
            self.tv_u += abs(inflow - self._last_command)
        self._last_command = inflow


def percentiles(values: list[float]) -> dict[str, float]:
    """p50, p99 and max of ``values`` (NaN for none)."""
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
    """What a run did, printed at its end and written next to the log as JSON.

    ``ise_cm2s``, ``ise_time_s`` and ``tv_u_cm3s`` are the run's :class:`TrackingMetrics`:
    the ISE [cm^2 s], the seconds it covers, and TV(u) [cm^3/s].
    """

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
    ise_cm2s: float = 0.0
    ise_time_s: float = 0.0
    tv_u_cm3s: float = 0.0
    safe_stop_sent: bool = False

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (schema :data:`SCHEMA`; non-finite numbers become null)."""

        def clean(value: Any) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, dict):
                return {key: clean(item) for key, item in value.items()}
            return value

        return clean(
            {
                "schema": SCHEMA,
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
                "ise_cm2s": self.ise_cm2s,
                "ise_time_s": self.ise_time_s,
                "tv_u_cm3s": self.tv_u_cm3s,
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
            f"  ISE {self.ise_cm2s:.6g} cm^2 s over {self.ise_time_s:.6g} s, TV(u) "
            f"{self.tv_u_cm3s:.6g} cm^3/s",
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
