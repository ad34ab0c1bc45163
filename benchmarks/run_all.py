"""Run every benchmark script in turn and collect their tables (``make bench``)."""

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = (
    "bench_stepper.py",
    "bench_swarm.py",
    "bench_scenarios.py",
    "bench_tune.py",
    "bench_optimisers.py",
    "bench_refine.py",
    "bench_memory.py",
    "bench_sharding.py",
    "bench_distributed.py",
    "bench_time_to_result.py",
    "bench_time_to_result.py --robust",
    "bench_bridge.py",
    "bench_output_feedback.py",
    "bench_constraints.py",
    "bench_pareto.py",
    "bench_validate.py",
)

if __name__ == "__main__":
    for script in SCRIPTS:
        print(f"== {script}", flush=True)
        name, *options = script.split()
        subprocess.run([sys.executable, str(HERE / name), *options], check=True)
    subprocess.run([sys.executable, str(HERE / "collect.py")], check=True)
