"""Tuning throughput with the swarm sharded over 1 and 2 devices.

The tuner (``smcjax.tune(..., devices=N)``) on the Van der Pol scenario (examples/
van_der_pol_tracking.toml, 1000 RK4 steps per rollout) with a 256-particle MPSO swarm. JAX
fixes its devices when it starts, so each measurement runs in a fresh process:

- ``python benchmarks/bench_sharding.py`` (default): CPU, with N = 1 and N = 2 host devices
  forced by ``XLA_FLAGS=--xla_force_host_platform_device_count=N``; results to
  benchmarks/results/sharding.json and sharding.md.
- ``python benchmarks/bench_sharding.py --backend default``: the default backend (e.g. the
  GPUs of the machine) with N = 1, 2, 4 ... up to its device count; results to
  benchmarks/results/sharding_<platform>.json and .md.

Two throughputs per device count: the whole tune (MPSO; the devices synchronise once per
iteration to gather the swarm's costs) and one sharded swarm evaluation alone. Each run also
checks that its gains equal the one-device gains, bit for bit.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
SWARM = dict(particles=256, subswarms=4, iterations=10, seed=0, checkpoint_every=10)


def swarm_call_time(scenario, devices: int, repeats: int = 10) -> float:
    """Median time of one sharded swarm evaluation (the tuner's batch, no optimiser)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from smcjax._cost import make_cost
    from smcjax._sharding import shard_batch

    particles = SWARM["particles"]
    batch = jax.jit(shard_batch(jax.vmap(make_cost(scenario)), devices, particles))
    gains = jnp.asarray([scenario.controller.gains[n] for n in scenario.tuning.names])
    swarm = gains * (1.0 + 0.1 * jnp.linspace(-1.0, 1.0, particles))[:, None]
    jax.block_until_ready(batch(swarm))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(batch(swarm))
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def worker(devices: int) -> dict:
    """One measurement in this process: tune on ``devices`` devices (and on one, to compare)."""
    import jax

    import smcjax as sj

    scenario = sj.load_scenario(SCENARIO)
    reference = sj.tune(scenario, devices=1, **SWARM) if devices > 1 else None
    result = sj.tune(scenario, devices=devices, **SWARM)
    device = jax.devices()[0]
    rollouts = result.timing["rollouts"]
    steps = result.timing["steps_per_rollout"]
    call = swarm_call_time(scenario, devices)
    return {
        "devices": devices,
        "device": f"{device.device_kind} ({device.platform})",
        "compile_s": result.timing["compile_s"],
        "run_s": result.timing["run_s"],
        "rollouts_per_s": rollouts / result.timing["run_s"],
        "rollout_steps_per_s": rollouts * steps / result.timing["run_s"],
        "swarm_call_s": call,
        "swarm_call_rollouts_per_s": SWARM["particles"] / call,
        "equal_to_one_device": reference is None
        or (reference.gains == result.gains and reference.history == result.history),
    }


def run_worker(devices: int, backend: str) -> dict:
    env = dict(os.environ)
    if backend == "cpu":
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
        env["JAX_PLATFORMS"] = "cpu"
    done = subprocess.run(
        [sys.executable, __file__, "--worker", str(devices)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def device_counts(backend: str) -> list[int]:
    if backend == "cpu":
        return [1, 2]
    import jax

    counts, n = [], 1
    while n <= jax.device_count() and SWARM["particles"] % n == 0:
        counts.append(n)
        n *= 2
    return counts


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("cpu", "default"), default="cpu")
    parser.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker)))
        return
    rows = [run_worker(n, args.backend) for n in device_counts(args.backend)]
    for key in ("rollouts_per_s", "swarm_call_rollouts_per_s"):
        for row in rows:
            row[key.replace("rollouts_per_s", "speedup")] = row[key] / rows[0][key]
    print(f"device: {rows[0]['device']}")
    result = {
        "scenario": "examples/van_der_pol_tracking.toml",
        "swarm": SWARM,
        "machine": {
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "python": platform.python_version(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
        },
        "runs": rows,
    }
    suffix = "" if args.backend == "cpu" else f"_{rows[0]['device'].split('(')[-1][:-1]}"
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / f"sharding{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"Device: {rows[0]['device']}; {os.cpu_count()} cores, 1-minute load average "
        f"{result['machine']['load_average_1min']:.1f}. MPSO, {SWARM['particles']} particles "
        f"x {SWARM['iterations']} iterations, 1000 RK4 steps per rollout.",
        "",
        "| devices | tune: rollouts/s | speedup | one swarm call: rollouts/s | speedup | "
        "tune compile [s] | gains equal to 1 device |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['devices']} | {r['rollouts_per_s']:,.0f} | {r['speedup']:.2f} | "
            f"{r['swarm_call_rollouts_per_s']:,.0f} | {r['swarm_call_speedup']:.2f} | "
            f"{r['compile_s']:.2f} | {r['equal_to_one_device']} |"
        )
    (out / f"sharding{suffix}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
