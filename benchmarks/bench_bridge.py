"""How fast is the NumPy bridge, and how well does its loop keep time?

1. Compute time of one controller step: the PI-SMC law alone (``PiSmcLaw.__call__``), and the
   loop's whole per-step computation (NAMUR check, level, interlock, law, inverse valve
   characteristic, output current), each call timed on its own, median and p99.
2. Real-time lateness of the loop against the in-process simulated rig, in real time (speed
   1, not sped up), for ``--duration`` seconds (60 by default) at 10 Hz and at 100 Hz:
   lateness p50 / p99 / max of the step start after its absolute deadline, overruns,
   missed deadlines, and the per-step compute and I/O times the loop logs.

Writes benchmarks/results/bridge.json and bridge.md. The machine is whatever runs it: on a
shared or loaded computer the tails (p99, max) measure the operating system's scheduling as
much as the bridge.

Run: ``python benchmarks/bench_bridge.py [--duration 60]``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import random
import sys
import time
from pathlib import Path

import numpy as np

from smcjax.bridge import (
    LoopConfig,
    PiSmcGains,
    PiSmcLaw,
    PiSmcSettings,
    ProcessConfig,
    RealTimeLoop,
    Reference,
    ScaledClock,
    SimIO,
    SimProcess,
    StepLog,
    TankParams,
    VirtualClock,
)

ROOT = Path(__file__).resolve().parent
RIG = TankParams(F_in_max=416.6667)
GAINS = PiSmcGains(Kp=10.0, Ki=2.0, k=5.0, ksc=1.5)
SETTINGS = PiSmcSettings(alpha=0.5, switching="sat", boundary=0.5)


def law_compute_times(calls: int = 200_000) -> np.ndarray:
    """Wall time of each of ``calls`` law evaluations at noisy levels around the set-point."""
    law = PiSmcLaw(GAINS, SETTINGS, RIG, sample_time=0.1, model_level_floor=1.0)
    rng = random.Random(0)
    levels = [30.0 + rng.gauss(0.0, 0.05) for _ in range(calls)]
    times = np.empty(calls)
    clock = time.perf_counter
    for i, level in enumerate(levels):
        start = clock()
        law(level, 30.0)
        times[i] = clock() - start
    return times


def make_loop(period: float, duration: float, clock) -> tuple[RealTimeLoop, io.StringIO]:
    process = SimProcess(ProcessConfig(plant=RIG, level0=30.0, initial_valve_ma=18.67))
    law = PiSmcLaw(GAINS, SETTINGS, RIG, sample_time=period, model_level_floor=1.0)
    stream = io.StringIO()
    loop = RealTimeLoop(
        SimIO(process, clock.now),
        law,
        Reference.constant(30.0),
        RIG,
        LoopConfig.for_plant(RIG, period=period, duration=duration),
        log=StepLog(stream),
        clock=clock,
        notify=lambda message: None,
    )
    return loop, stream


def loop_compute_times(steps: int = 20_000) -> dict:
    """The loop's logged per-step compute time over a virtual-clock run (no waiting)."""
    loop, _ = make_loop(0.1, steps * 0.1, VirtualClock())
    summary = loop.run()
    return summary.compute_s


def stats(values: np.ndarray) -> dict:
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "max": float(values.max()),
    }


def real_time_run(rate_hz: float, duration: float) -> dict:
    loop, _ = make_loop(1.0 / rate_hz, duration, ScaledClock(1.0))
    summary = loop.run()
    return {
        "rate_hz": rate_hz,
        "period_s": 1.0 / rate_hz,
        "duration_s": duration,
        "steps": summary.steps,
        "overruns": summary.overruns,
        "missed_deadlines": summary.missed,
        "lateness_s": summary.lateness_s,
        "compute_s": summary.compute_s,
        "io_s": summary.io_s,
        "wall_s": summary.wall_s,
        "final_level_cm": summary.final_level_cm,
    }


def markdown(result: dict) -> str:
    law = result["law_compute_s"]
    step = result["loop_compute_s"]
    lines = [
        "| measurement | p50 / median | p99 | max |",
        "|---|---|---|---|",
        f"| PI-SMC law, one step [us] | {law['median'] * 1e6:.2f} | {law['p99'] * 1e6:.2f} | "
        f"{law['max'] * 1e6:.1f} |",
        f"| loop compute per step (chain + law) [us] | {step['p50'] * 1e6:.2f} | "
        f"{step['p99'] * 1e6:.2f} | {step['max'] * 1e6:.1f} |",
    ]
    for run in result["real_time"]:
        late = run["lateness_s"]
        lines.append(
            f"| lateness at {run['rate_hz']:g} Hz, {run['duration_s']:g} s real time [ms] | "
            f"{late['p50'] * 1e3:.3f} | {late['p99'] * 1e3:.3f} | {late['max'] * 1e3:.3f} |"
        )
    lines.append("")
    lines.append(
        "| rate | steps | overruns | missed deadlines | compute p50 [us] | I/O (sim) p50 [us] |"
    )
    lines.append("|---|---|---|---|---|---|")
    for run in result["real_time"]:
        lines.append(
            f"| {run['rate_hz']:g} Hz | {run['steps']} | {run['overruns']} | "
            f"{run['missed_deadlines']} | {run['compute_s']['p50'] * 1e6:.1f} | "
            f"{run['io_s']['p50'] * 1e6:.1f} |"
        )
    machine = result["machine"]
    lines.append("")
    lines.append(
        f"Measured on {machine['cpus']} CPU(s), Python {machine['python']}, "
        f"load average {machine['load_average']} at the start; lateness is the step's start "
        "after its absolute deadline on the monotonic clock."
    )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="real-time run length [s]")
    parser.add_argument("--out", type=Path, default=ROOT / "results", help="results folder")
    args = parser.parse_args(argv)

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print("timing the law ...", flush=True)
    law = stats(law_compute_times())
    print("timing the loop's per-step compute ...", flush=True)
    step = loop_compute_times()
    real_time = []
    for rate in (10.0, 100.0):
        print(f"running {args.duration:g} s in real time at {rate:g} Hz ...", flush=True)
        real_time.append(real_time_run(rate, args.duration))
    result = {
        "benchmark": "bridge",
        "law_compute_s": law,
        "loop_compute_s": step,
        "real_time": real_time,
        "machine": {
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
            "load_average": [round(x, 2) for x in load],
            "platform": sys.platform,
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bridge.json").write_text(json.dumps(result, indent=2) + "\n")
    table = markdown(result)
    (args.out / "bridge.md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
