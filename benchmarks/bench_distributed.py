"""Several processes: the speed-up of a large robust tune over two processes on this machine.

The tune (MPSO, 256 particles, the Van der Pol scenario of examples/van_der_pol_tracking.toml
under the robust grid of ``bench_sharding.py``: mu, b, a +-10 % at 8 corners under 2
disturbances, 16 scenarios per particle, 4,096 rollouts of 1000 RK4 steps per iteration) runs

- in one process with one CPU device (``SMCJAX_HOST_DEVICES=1``): the baseline;
- in two processes of one CPU device each, joined with ``smcjax.initialize_distributed`` on
  127.0.0.1 (Gloo collectives over TCP), the swarm sharded over the two processes' devices,
  as two one-core hosts would run it;
- in one process with two CPU devices (``--devices 2``): the same sharding within one host,
  for comparison.

Each process compiles with a first tune (another seed), then runs ``REPEATS`` identical warm
tunes; the best run time counts (the machine is shared), compilation excluded. The
speed-up is the baseline's run time over the other's; the gains and history of each are
compared with the baseline's. Every process also reports the wall time of its whole life
(imports, joining, compiling, the tunes).

``python benchmarks/bench_distributed.py``: results to benchmarks/results/distributed.json
and distributed.md.
"""

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
ROBUST = {
    "vary": {"mu": 0.1, "b": 0.1, "a": 0.1},
    "disturbances": [
        {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
        {"kind": "sine", "amplitude": 12.0, "omega": 1.5},
    ],
}
PARTICLES, SUBSWARMS, ITERATIONS = 256, 2, 10
REPEATS = 3


def worker(args) -> dict:
    """One process of a run: join (if several), compile, time ``REPEATS`` warm tunes."""
    began = time.perf_counter()
    import smcjax as sj

    if args.num_processes > 1:
        sj.initialize_distributed(f"127.0.0.1:{args.port}", args.num_processes, args.process_id)
    import jax

    scenario = sj.scenario_from_dict({**sj.load_scenario(SCENARIO).to_dict(), "robust": ROBUST})
    cost_fn = sj.robust_cost(scenario)
    swarm = dict(
        particles=PARTICLES,
        subswarms=SUBSWARMS,
        iterations=ITERATIONS,
        cost_fn=cost_fn,
        devices=args.devices,
    )
    sj.tune(scenario, seed=1, **swarm)
    runs = [sj.tune(scenario, seed=0, **swarm) for _ in range(REPEATS)]
    best = min(runs, key=lambda run: run.timing["run_s"])
    return {
        "process": jax.process_index(),
        "processes": jax.process_count(),
        "devices": best.timing["devices"],
        "run_s": [run.timing["run_s"] for run in runs],
        "best_run_s": best.timing["run_s"],
        "gains": best.gains,
        "history": best.history,
        "cost": best.cost,
        "wall_s": time.perf_counter() - began,
    }


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def run_processes(count: int, host_devices: int, devices) -> list[dict]:
    """``count`` worker processes of ``host_devices`` CPU devices each; their reports."""
    env = {**os.environ, "SMCJAX_HOST_DEVICES": str(host_devices), "JAX_PLATFORMS": "cpu"}
    env.pop("XLA_FLAGS", None)
    port = _free_port()
    workers = [
        subprocess.Popen(
            [
                sys.executable,
                __file__,
                "--worker",
                "--num-processes",
                str(count),
                "--process-id",
                str(index),
                "--port",
                str(port),
                "--devices",
                str(devices),
            ],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for index in range(count)
    ]
    reports = []
    for process in workers:
        stdout, stderr = process.communicate(timeout=1800)
        if process.returncode != 0:
            raise RuntimeError(f"worker failed ({process.returncode}): {stderr[-2000:]}")
        reports.append(json.loads(stdout.strip().splitlines()[-1]))
    return reports


def _relative_difference(result: dict, reference: dict) -> float:
    import numpy as np

    pairs = [(result["gains"][k], reference["gains"][k]) for k in reference["gains"]]
    pairs += list(zip(result["history"], reference["history"], strict=True))
    a, b = np.asarray(pairs).T
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


CASES = (
    # (label, processes, CPU devices per process, tune's devices)
    ("one process, one device", 1, 1, 1),
    ("one process, two devices (--devices 2)", 1, 2, 2),
    ("two processes, one device each (--distributed)", 2, 1, "auto"),
)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--num-processes", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--process-id", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--devices", default="1", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        args.devices = args.devices if args.devices == "auto" else int(args.devices)
        print(json.dumps(worker(args)))
        return
    load_before = os.getloadavg()[0]
    rows = []
    baseline = None
    one_process = {}  # devices -> process 0's report of the one-process run
    for label, processes, host_devices, devices in CASES:
        reports = run_processes(processes, host_devices, devices)
        first = reports[0]
        baseline = baseline or first
        if processes == 1:
            one_process[first["devices"]] = first
        alike = one_process.get(first["devices"], first)
        row = {
            "case": label,
            "processes": processes,
            "devices": first["devices"],
            "run_s": first["run_s"],
            "best_run_s": first["best_run_s"],
            "speedup": baseline["best_run_s"] / first["best_run_s"],
            "wall_s": [report["wall_s"] for report in reports],
            "same_result": first["gains"] == baseline["gains"]
            and first["history"] == baseline["history"],
            "max_relative_difference": _relative_difference(first, baseline),
            "same_as_one_process": first["gains"] == alike["gains"]
            and first["history"] == alike["history"],
            "processes_agree": all(
                report["gains"] == first["gains"] and report["history"] == first["history"]
                for report in reports
            ),
        }
        rows.append(row)
        print(label, round(row["speedup"], 2), flush=True)
    result = {
        "scenario": "examples/van_der_pol_tracking.toml",
        "robust": ROBUST,
        "swarm": {
            "particles": PARTICLES,
            "subswarms": SUBSWARMS,
            "iterations": ITERATIONS,
            "scenarios_per_particle": 16,
            "rollout_steps_per_iteration": PARTICLES * 16 * 1000,
        },
        "machine": {
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": [load_before, os.getloadavg()[0]],
            "python": platform.python_version(),
        },
        "cases": rows,
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "distributed.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = markdown_lines(result)
    (out / "distributed.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def markdown_lines(result: dict) -> list[str]:
    machine, swarm = result["machine"], result["swarm"]
    load_before, load_after = machine["load_average_1min"]
    lines = [
        f"{machine['cpu_count']} cores, 1-minute load average {load_before:.1f} before and "
        f"{load_after:.1f} after (the machine was shared with other work). Robust MPSO tune "
        f"of the Van der Pol scenario: {swarm['particles']} particles x "
        f"{swarm['scenarios_per_particle']} scenarios, 1000 RK4 steps per rollout, "
        f"{swarm['iterations']} iterations ({swarm['rollout_steps_per_iteration']:,} rollout "
        f"steps per iteration). Run time = the best of {REPEATS} warm tunes of process 0 "
        "(compilation excluded); speed-up = the one-process, one-device run time over it. "
        "*Same* = gains and history equal to the one-device run's bit for bit, else their "
        "largest relative difference; *as one process* = gains and history equal bit for bit "
        "to those of one process with as many devices; *processes agree* = every process "
        "ended with the same gains and history. *Wall* = each process's whole life "
        f"(imports, joining, a compiling tune and the {REPEATS} timed ones).",
        "",
        "| run | devices | run time [s] | speed-up | same | as one process | processes agree "
        "| wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in result["cases"]:
        same = "True" if row["same_result"] else f"{row['max_relative_difference']:.1e}"
        wall = ", ".join(f"{w:.1f}" for w in row["wall_s"])
        lines.append(
            f"| {row['case']} | {row['devices']} | {row['best_run_s']:.3f} | "
            f"{row['speedup']:.2f} | {same} | {row['same_as_one_process']} | "
            f"{row['processes_agree']} | {wall} |"
        )
    return lines


if __name__ == "__main__":
    main()
