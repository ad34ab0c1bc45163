"""Time to result: the first tune, a second one in the same process, a second process.

The thesis's Van der Pol tune (examples/van_der_pol_tracking.toml, MPSO 50 x 90, 1000 RK4
steps) as a user meets it, measured in one run, each part in a fresh process:

1. ``smcjax tune`` twice with a new, empty ``SMCJAX_CACHE_DIR``: the first process compiles
   and fills the persistent cache, the second loads its programs from it (target: <= 0.6x
   the first's wall time). Each command's summary line reports compile time and cache hits.
2. In one Python process without the persistent cache (``SMCJAX_CACHE_DIR=""``): import,
   ``smcjax.tune`` with seed 0, then ``smcjax.tune`` with seed 1 (target: the second call
   at most 2x its own run time + 0.2 s; it compiles nothing), then ``smcjax.refine`` from
   the first tune's gains and from the second's (another learning rate): the second
   refinement compiles nothing either.

Writes benchmarks/results/time_to_result.json and .md.

The robust tank tune (``--robust``: examples/conical_tank_leak.toml's loop with a
3-parameter x 2-disturbance ``[robust]`` grid, MPSO 64 x 10, 10,000 steps per rollout),
measured the same way, writes benchmarks/results/time_to_result_robust.json and .md:

3. ``smcjax tune --robust`` twice with a new, empty ``SMCJAX_CACHE_DIR``, each process split
   into its imports, JAX's tracing, lowering (a loaded program's deserialisation included)
   and XLA compiling (or loading from the persistent cache), and the run (target: the
   second process's wall time <= its run + 3.5 s, interpreter start and imports included;
   the same gains, cost and history as the first).
4. In one process on every core: the same tune with ``devices=1`` and the default
   (``"auto"``), warm, alternating, ``ROBUST_REPEATS`` times each (target: auto >= 1.6x
   ``devices=1`` on 2 cores, the same gains, cost and history bit for bit).

``python benchmarks/bench_time_to_result.py [--robust]``: the Van der Pol part, or the
robust tank part alone.
"""

import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
IN_PROCESS = """
import json, time
start = time.perf_counter()
import smcjax as sj
scenario = sj.load_scenario({scenario!r})
imported = time.perf_counter()
first = sj.tune(scenario, seed=0)
after_first = time.perf_counter()
second = sj.tune(scenario, seed=1)
after_second = time.perf_counter()
# Refinement (200 Adam steps) from the first tune's gains, then from the second's with
# another learning rate: other start gains and settings, the same structure.
refined = sj.refine(first.to_json())
after_refine = time.perf_counter()
again = sj.refine(second.to_json(), lr=0.02)
after_again = time.perf_counter()
print(json.dumps({{
    "import_s": imported - start,
    "first_s": after_first - imported,
    "first_timing": first.timing,
    "second_s": after_second - after_first,
    "second_timing": second.timing,
    "refine_first_s": after_refine - after_second,
    "refine_first_timing": refined.timing,
    "refine_second_s": after_again - after_refine,
    "refine_second_timing": again.timing,
}}))
"""


def _env(cache: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["SMCJAX_CACHE_DIR"] = cache
    env["JAX_PLATFORMS"] = env.get("JAX_PLATFORMS", "cpu")
    return env


def cli_tune(cache: str, out: Path) -> dict:
    command = [sys.executable, "-m", "smcjax", "tune", str(SCENARIO), "--out", str(out)]
    start = time.perf_counter()
    done = subprocess.run(
        [*command, "--quiet"], env=_env(cache), capture_output=True, text=True, check=True
    )
    wall = time.perf_counter() - start
    summary = next(line for line in done.stdout.splitlines() if "compile" in line).strip()
    counts = re.search(r"\((\d+) compiled, (\d+) from the cache\)", summary)
    return {
        "wall_s": wall,
        "summary": summary,
        "compiled": int(counts.group(1)),
        "cache_hits": int(counts.group(2)),
        "gains": json.loads(out.read_text())["gains"],
    }


ROBUST_GRID = """
[robust]
vary = { R = 0.1, discharge = 0.1, leak = 0.2 }
disturbances = [{ kind = "none" }, { kind = "sine", amplitude = 0.05, omega = 0.1 }]
"""
ROBUST_SWARM = ["--robust", "--particles", "64", "--subswarms", "2", "--iterations", "10"]
ROBUST_REPEATS = 4
# One `smcjax tune` process, split: imports, then the command in process with JAX's own
# duration events summed (tracing, lowering to StableHLO, XLA's compile or cache load).
PHASES = """
import json, sys, time
start = time.perf_counter()
import jax
from smcjax._cli.main import main
import smcjax._cli.tune, smcjax._tuning.robust, smcjax._tuning.tune  # what the command uses
from jax._src import dispatch
imported = time.perf_counter()
phases = {"trace_s": 0.0, "lower_s": 0.0, "compile_s": 0.0}
names = {dispatch.JAXPR_TRACE_EVENT: "trace_s", dispatch.JAXPR_TO_MLIR_MODULE_EVENT: "lower_s",
         dispatch.BACKEND_COMPILE_EVENT: "compile_s"}
def listen(event, duration, **_):
    if event in names:
        phases[names[event]] += duration
jax.monitoring.register_event_duration_secs_listener(listen)
status = main(["tune", *sys.argv[1:], "--quiet"])
done = time.perf_counter()
timing = json.load(open(sys.argv[sys.argv.index("--out") + 1]))["timing"]
print(json.dumps({"status": status, "import_s": imported - start, "command_s": done - imported,
                  **phases, "run_s": timing["run_s"], "devices": timing["devices"]}))
"""
# In one process: the warm tune on one device and by default, alternating.
SPEED = """
import json, sys
import smcjax as sj
scenario = sj.load_scenario(sys.argv[1])
cost = sj.robust_cost(scenario)
swarm = dict(particles=64, subswarms=2, iterations=10, cost_fn=cost)
runs = {"1": [], "auto": []}
def run(d):
    return sj.tune(scenario, devices=1 if d == "1" else d, **swarm)
first = {d: run(d) for d in runs}
for i in range(int(sys.argv[2])):
    for d in (("1", "auto") if i % 2 == 0 else ("auto", "1")):
        runs[d].append(run(d).timing["run_s"])
one, auto = first["1"], first["auto"]
print(json.dumps({"run_s": runs, "devices": auto.timing["devices"],
                  "same": [auto.gains == one.gains, auto.cost == one.cost,
                           auto.history == one.history]}))
"""


def robust_process(cache: str, scenario: Path, out: Path) -> dict:
    command = [sys.executable, "-c", PHASES, str(scenario), *ROBUST_SWARM, "--out", str(out)]
    start = time.perf_counter()
    done = subprocess.run(command, env=_env(cache), capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    phases = json.loads(done.stdout.strip().splitlines()[-1])
    document = json.loads(out.read_text())
    return {
        "wall_s": wall,
        **phases,
        "other_s": wall - phases["import_s"] - phases["command_s"],
        "gains": document["gains"],
        "cost": document["cost"],
        "history": document["history"],
    }


def robust_main():
    import statistics

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="smcjax-ttr-") as scratch:
        scenario = Path(scratch) / "tank_robust.toml"
        scenario.write_text(
            (ROOT.parent / "examples" / "conical_tank_leak.toml").read_text() + ROBUST_GRID
        )
        cache = str(Path(scratch) / "cache")
        first = robust_process(cache, scenario, Path(scratch) / "G1.json")
        second = robust_process(cache, scenario, Path(scratch) / "G2.json")
        done = subprocess.run(
            [sys.executable, "-c", SPEED, str(scenario), str(ROBUST_REPEATS)],
            env=_env(cache),
            capture_output=True,
            text=True,
            check=True,
        )
    speed = json.loads(done.stdout.strip().splitlines()[-1])
    one, auto = speed["run_s"]["1"], speed["run_s"]["auto"]
    pairs = [a / b for a, b in zip(one, auto, strict=True)]
    result = {
        "scenario": "examples/conical_tank_leak.toml + [robust] R, discharge, leak x 2 "
        "disturbances (16 scenarios)",
        "swarm": "MPSO 64 x 10, 10,000 RK4 steps per rollout",
        "machine": {
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": [load_before, os.getloadavg()[0]],
            "python": platform.python_version(),
        },
        "first_process": first,
        "second_process": second,
        "second_process_budget_s": second["run_s"] + 3.5,
        "same_result": [first[k] == second[k] for k in ("gains", "cost", "history")],
        "speed": {**speed, "pair_ratios": pairs, "median_ratio": statistics.median(pairs)},
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "time_to_result_robust.json").write_text(json.dumps(result, indent=2) + "\n")
    rows = []
    for label, run in (("first (empty cache)", first), ("second", second)):
        rows.append(
            f"| {label} | {run['wall_s']:.2f} | {run['import_s']:.2f} | {run['trace_s']:.2f} | "
            f"{run['lower_s']:.2f} | {run['compile_s']:.2f} | {run['run_s']:.2f} | "
            f"{run['devices']} |"
        )
    lines = [
        f"The robust tank tune ({result['swarm']}, {result['scenario']}), {os.cpu_count()} "
        f"cores, 1-minute load average {load_before:.1f} before and {os.getloadavg()[0]:.1f} "
        "after (the machine was shared with other work: wall times are noisy).",
        "",
        "| `smcjax tune --robust` process | wall [s] | imports [s] | tracing [s] | lowering "
        "[s] | XLA compile or cache load [s] | run [s] | devices |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Second process: {second['wall_s']:.2f} s against its run + 3.5 s = "
        f"{result['second_process_budget_s']:.2f} s. The same gains, cost and history in both "
        f"processes: {all(result['same_result'])}. (Tracing, lowering and compiling overlap "
        "where JAX nests them; the rest of the wall time is the interpreter's start, reading the "
        "scenario, building the grid and writing the result.)",
        "",
        f"Warm, in one process, alternating ({ROBUST_REPEATS} runs each): `devices=1` "
        f"{', '.join(f'{t:.2f}' for t in one)} s; default (`auto`, {speed['devices']} devices) "
        f"{', '.join(f'{t:.2f}' for t in auto)} s; ratio per pair "
        f"{', '.join(f'{r:.2f}' for r in pairs)} (median {result['speed']['median_ratio']:.2f}x; "
        f"target 1.6x). The same gains, cost and history: {all(speed['same'])}.",
    ]
    (out / "time_to_result_robust.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    if "--robust" in sys.argv[1:]:
        return robust_main()
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="smcjax-ttr-") as scratch:
        cache = str(Path(scratch) / "cache")
        first = cli_tune(cache, Path(scratch) / "G1.json")
        second = cli_tune(cache, Path(scratch) / "G2.json")
        done = subprocess.run(
            [sys.executable, "-c", IN_PROCESS.format(scenario=str(SCENARIO))],
            env=_env(""),
            capture_output=True,
            text=True,
            check=True,
        )
    in_process = json.loads(done.stdout.strip().splitlines()[-1])
    second_run = in_process["second_timing"]["run_s"]
    result = {
        "scenario": "examples/van_der_pol_tracking.toml",
        "swarm": "MPSO 50 x 90 (the CLI's defaults)",
        "machine": {
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": [load_before, os.getloadavg()[0]],
            "python": platform.python_version(),
        },
        "cli": {"first_process": first, "second_process": second},
        "second_process_ratio": second["wall_s"] / first["wall_s"],
        "same_gains": first["gains"] == second["gains"],
        "in_process": in_process,
        "second_call_budget_s": 2.0 * second_run + 0.2,
        "second_refine_budget_s": 2.0 * in_process["refine_second_timing"]["run_s"] + 0.2,
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "time_to_result.json").write_text(json.dumps(result, indent=2) + "\n")
    t1, t2 = in_process["first_timing"], in_process["second_timing"]
    r1, r2 = in_process["refine_first_timing"], in_process["refine_second_timing"]
    lines = [
        f"{result['swarm']} on the Van der Pol scenario, {os.cpu_count()} cores, 1-minute load "
        f"average {load_before:.1f} before and {os.getloadavg()[0]:.1f} after (the machine was "
        "shared: wall times are noisy, the ratios were measured minutes apart).",
        "",
        "| call | wall [s] | of which compile [s] | compiled | from the cache | target |",
        "|---|---|---|---|---|---|",
        f"| `smcjax tune`, first process (empty cache) | {first['wall_s']:.2f} | "
        f"{_compile_of(first)} | {first['compiled']} | {first['cache_hits']} | |",
        f"| `smcjax tune`, second process | {second['wall_s']:.2f} | {_compile_of(second)} | "
        f"{second['compiled']} | {second['cache_hits']} | "
        f"{result['second_process_ratio']:.2f}x the first (<= 0.6x) |",
        f"| `import smcjax` (Python, no persistent cache) | {in_process['import_s']:.2f} "
        "| | | | |",
        f"| `smcjax.tune`, first call | {in_process['first_s']:.2f} | {t1['compile_s']:.2f} | "
        f"{t1['compilations']} | {t1['cache_hits']} | |",
        f"| `smcjax.tune`, second call (seed 1) | {in_process['second_s']:.2f} | "
        f"{t2['compile_s']:.2f} | {t2['compilations']} | {t2['cache_hits']} | <= 2 x run "
        f"({second_run:.2f} s) + 0.2 s = {result['second_call_budget_s']:.2f} s |",
        f"| `smcjax.refine`, first call | {in_process['refine_first_s']:.2f} | "
        f"{r1['compile_s']:.2f} | {r1['compilations']} | {r1['cache_hits']} | |",
        f"| `smcjax.refine`, second call (other start, lr) | {in_process['refine_second_s']:.2f}"
        f" | {r2['compile_s']:.2f} | {r2['compilations']} | {r2['cache_hits']} | <= 2 x run "
        f"({r2['run_s']:.2f} s) + 0.2 s = {result['second_refine_budget_s']:.2f} s |",
        "",
        f"Both processes found the same gains: {result['same_gains']}.",
    ]
    (out / "time_to_result.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _compile_of(run: dict) -> str:
    match = re.search(r"compile ([0-9.]+) s", run["summary"])
    return match.group(1) if match else ""


if __name__ == "__main__":
    main()
