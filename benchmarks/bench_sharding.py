"""Every core by default: tuning speed-up against devices, swarm sizes 50 to 10,000 and a
robust grid, in one run.

``import smcjax`` shows one CPU device per core (``smcjax._xla_flags``), so one process
measures every device count: for each batch the same tune (MPSO, the Van der Pol scenario of
examples/van_der_pol_tracking.toml, 1000 RK4 steps per rollout) runs warm with
``devices=1``, ``2``, ... up to the device count and ``"auto"``; the speed-up is the
one-device run time over the N-device one, and every run's gains and history are compared
with the one-device run (bit for bit). A second process started with
``SMCJAX_HOST_DEVICES=1`` (JAX's single CPU device) runs the one-device tunes again: the
ratio says whether the extra devices slow the one-device path.

- ``python benchmarks/bench_sharding.py``: CPU; results to benchmarks/results/sharding.json
  and sharding.md.
- ``python benchmarks/bench_sharding.py --backend default``: the default backend (e.g. the
  GPUs of the machine), to sharding_<platform>.json and .md.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
# (label, particles, iterations, robust): iterations shrink as the batch grows, so that each
# row measures a few hundred milliseconds of one-device work.
CASES = (
    ("50 particles", 50, 30, False),
    ("256 particles", 256, 10, False),
    ("1,000 particles", 1000, 5, False),
    ("10,000 particles", 10_000, 3, False),
    ("robust grid: 256 particles x 16 scenarios", 256, 3, True),
)
# The grid: mu, b, a each +-10 % (8 corners) under 2 disturbances.
ROBUST = {
    "vary": {"mu": 0.1, "b": 0.1, "a": 0.1},
    "disturbances": [
        {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
        {"kind": "sine", "amplitude": 12.0, "omega": 1.5},
    ],
}


def scenario_of(robust: bool):
    import smcjax as sj

    scenario = sj.load_scenario(SCENARIO)
    if not robust:
        return scenario
    return sj.scenario_from_dict({**scenario.to_dict(), "robust": ROBUST})


REPEATS = 3  # warm runs per measurement; the best one counts (the machine is shared)


def timed_tune(particles, iterations, robust, devices):
    """Best warm run of ``REPEATS`` identical tunes (compiled by a first run with another
    seed); ``timing["run_s"]`` is the best run time."""
    import smcjax as sj

    scenario = scenario_of(robust)
    cost_fn = sj.robust_cost(scenario) if robust else None
    swarm = dict(particles=particles, subswarms=2, iterations=iterations, cost_fn=cost_fn)
    sj.tune(scenario, seed=1, devices=devices, **swarm)
    runs = [sj.tune(scenario, seed=0, devices=devices, **swarm) for _ in range(REPEATS)]
    return min(runs, key=lambda run: run.timing["run_s"])


def _relative_difference(result, reference) -> float:
    """Largest relative difference of the gains and the history from the reference's."""
    import numpy as np

    pairs = [(result.gains[k], reference.gains[k]) for k in reference.gains]
    pairs += list(zip(result.history, reference.history, strict=True))
    a, b = np.asarray(pairs).T
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def one_device_worker() -> list:
    return [timed_tune(p, i, r, 1).timing["run_s"] for _, p, i, r in CASES]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("cpu", "default"), default="cpu")
    parser.add_argument("--one-device-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one_device_worker:
        print(json.dumps(one_device_worker()))
        return
    if args.backend == "cpu":
        os.environ["JAX_PLATFORMS"] = "cpu"
    import jax

    import smcjax  # noqa: F401  (its XLA flags before JAX starts)

    count = jax.device_count()
    counts = sorted({1, *[n for n in (2, 4, 8, 16, 32, 64) if n <= count], count})
    load_before = os.getloadavg()[0]
    rows = []
    for label, particles, iterations, robust in CASES:
        reference = timed_tune(particles, iterations, robust, 1)
        row = {"case": label, "particles": particles, "iterations": iterations, "runs": {}}
        row["robust"] = robust
        rollouts = reference.timing["rollouts"] * (16 if robust else 1)
        row["rollout_steps"] = rollouts * reference.timing["steps_per_rollout"]
        for devices in [*counts, "auto"]:
            result = (
                reference if devices == 1 else timed_tune(particles, iterations, robust, devices)
            )
            row["runs"][str(devices)] = {
                "devices": result.timing["devices"],
                "run_s": result.timing["run_s"],
                "speedup": reference.timing["run_s"] / result.timing["run_s"],
                "same_result": result.gains == reference.gains
                and result.history == reference.history,
                "max_relative_difference": _relative_difference(result, reference),
            }
        rows.append(row)
        print(label, {k: round(v["speedup"], 2) for k, v in row["runs"].items()}, flush=True)
    one_device = None
    if args.backend == "cpu":
        env = {**os.environ, "SMCJAX_HOST_DEVICES": "1"}
        env.pop("XLA_FLAGS", None)
        done = subprocess.run(
            [sys.executable, __file__, "--one-device-worker"],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        one_device = json.loads(done.stdout.strip().splitlines()[-1])
        for row, run_s in zip(rows, one_device, strict=True):
            row["one_device_process_run_s"] = run_s
            row["one_device_slowdown"] = row["runs"]["1"]["run_s"] / run_s
    device = jax.devices()[0]
    result = {
        "scenario": "examples/van_der_pol_tracking.toml",
        "robust": ROBUST,
        "machine": {
            "device": f"{device.device_kind} ({device.platform})",
            "devices": count,
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": [load_before, os.getloadavg()[0]],
            "python": platform.python_version(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
        },
        "cases": rows,
    }
    suffix = "" if args.backend == "cpu" else f"_{device.platform}"
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / f"sharding{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = markdown_lines(result)
    (out / f"sharding{suffix}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


# The all-cores target: a large batch (a robust grid, >= 256 particles) at >= 0.8 x
# the device count by default.
TARGET_FRACTION = 0.8
LARGE_PARTICLES = 256


def markdown_lines(result: dict) -> list[str]:
    """The table of ``sharding.json``, and the default's verdict against the target."""
    from smcjax._tuning.sharding import MIN_STEPS_PER_DEVICE

    rows = result["cases"]
    counts = sorted(int(n) for n in rows[0]["runs"] if n.isdigit())
    count = max(counts)
    load_before, load_after = result["machine"]["load_average_1min"]
    header = " | ".join(f"{n} device{'s' if n > 1 else ''}" for n in counts)
    lines = [
        f"Device: {result['machine']['device']}, {count} devices; "
        f"{result['machine']['cpu_count']} cores, "
        f"1-minute load average {load_before:.1f} before and {load_after:.1f} after "
        "(the machine was shared). MPSO tune of the Van der Pol scenario, 1000 RK4 steps per "
        "rollout; speed-up = one-device run time / N-device run time, each the best of "
        f"{REPEATS} warm runs (compilation excluded); `auto` (the default) shows the count it "
        "chose. *Same* = every device count's gains and history equal to the one-device "
        "run's bit for bit, else their largest relative difference; *auto same* = the same "
        "for the default alone. "
        "*1-device process* = the one-device run time here over "
        "that of a process with a single CPU device (`SMCJAX_HOST_DEVICES=1`): above 1, the "
        "extra devices slow the one-device path.",
        "",
        f"| batch | rollout steps | one device [s] | {header} | auto | same | auto same "
        "| 1-device process |",
        "|---|---|---|" + "---|" * len(counts) + "---|---|---|---|",
    ]
    for row in rows:
        runs = row["runs"]
        cells = " | ".join(f"{runs[str(n)]['speedup']:.2f}" for n in counts)
        auto = runs["auto"]
        worst = max(r["max_relative_difference"] for r in runs.values())
        same = "True" if all(r["same_result"] for r in runs.values()) else f"{worst:.1e}"
        auto_same = "True" if auto["same_result"] else f"{auto['max_relative_difference']:.1e}"
        slowdown = row.get("one_device_slowdown")
        lines.append(
            f"| {row['case']} | {row['rollout_steps']:.2g} | {runs['1']['run_s']:.3f} | "
            f"{cells} | {auto['speedup']:.2f} ({auto['devices']}) | {same} | {auto_same} | "
            f"{'' if slowdown is None else f'{slowdown:.2f}'} |"
        )
    target = TARGET_FRACTION * count
    verdicts = []
    for row in rows:
        robust = row.get("robust", row["case"].startswith("robust"))
        if not (robust or row["particles"] >= LARGE_PARTICLES):
            continue
        auto = row["runs"]["auto"]
        forced = row["runs"][str(count)]["speedup"]
        if auto["speedup"] >= target:
            verdicts.append(f"{row['case']}: met ({auto['speedup']:.2f}x)")
        else:
            why = (
                "a robust grid stays on one device by default, its sharded costs differing in "
                "the last bits (docs/scaling.md, 'Same result')"
                if robust
                else f"below {MIN_STEPS_PER_DEVICE:,} rollout steps per device "
                "auto keeps it on one device, not reliably faster on this shared machine "
                "(docs/scaling.md)"
            )
            verdicts.append(
                f"{row['case']}: NOT met by default ({auto['speedup']:.2f}x against "
                f"{target:.1f}x; {count} devices forced: {forced:.2f}x): {why}"
            )
    lines += [
        "",
        f"Target: a large batch (a robust grid, >= {LARGE_PARTICLES} particles) at >= "
        f"{TARGET_FRACTION} x {count} = {target:.1f}x by default. " + "; ".join(verdicts) + ".",
    ]
    return lines


if __name__ == "__main__":
    main()
