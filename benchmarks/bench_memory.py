"""Memory of reverse-mode gradients over long horizons: plain scan vs checkpointed segments.

``smcjax.rollout`` without a trace runs its N steps as about sqrt(N) segments under
``jax.checkpoint`` (``smcjax._sim.simulate._scan``), so reverse mode keeps one segment's
residuals instead of every step's. For the pendulum stabilisation scenario
(examples/pendulum_stabilisation.toml: sampled RK4, dt = 1 ms) over horizons of 10^4 to 10^7
steps, nominal and over a robust grid of 4 corners, each case runs in its own subprocess and
records: XLA's memory estimate of the compiled value-and-gradient program, the process's
peak RSS after compiling and after the gradient ran, the time of one gradient and of one
forward rollout (after compilation), and the gradient, so that the plain and checkpointed
gradients can be compared. The largest plain cases are compiled only, not run on a shared
machine (their estimate is reported). A last table times the tuner's forward swarm cost
with and without the segments (``--swarm`` reruns it alone, ``--render`` redoes the
markdown from memory.json).

Writes benchmarks/results/memory.json and memory.md.
"""

import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "pendulum_stabilisation.toml"
# (steps, robust corners, run the plain scan too)
CASES = (
    (10_000, 0, True),
    (100_000, 0, True),
    (1_000_000, 0, True),
    (10_000_000, 0, False),
    (1_000_000, 4, True),
    (10_000_000, 4, False),
)
MB = 1e6


def child(steps: int, corners: int, variant: str, run: bool) -> dict:
    """One case, in this (fresh) process."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import smcjax as sj
    from smcjax._sim import simulate as _simulate
    from smcjax._spec.schema import scenario_from_dict
    from smcjax._tuning import resources as _resources
    from smcjax._tuning.cost import make_cost
    from smcjax._tuning.robust import robust_cost

    if variant == "plain":
        _simulate.CHECKPOINT_MIN_STEPS = 10**9
    scenario = sj.load_scenario(SCENARIO)
    data = scenario.to_dict()
    data["simulation"]["t1"] = steps * data["simulation"]["dt"]
    if corners:
        data["robust"] = {"vary": {"m": 0.1, "M": 0.1}, "aggregate": "worst"}
    scenario = scenario_from_dict(data)
    cost = robust_cost(scenario) if corners else make_cost(scenario)
    vector = jnp.asarray([scenario.controller.gains[n] for n in scenario.tuning.names])
    gradient = jax.jit(jax.value_and_grad(cost)).lower(vector).compile()
    out = {
        "xla_estimate_bytes": _resources.compiled_bytes(gradient),
        "rss_after_compile_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }
    if not run:
        return out
    forward = jax.jit(cost).lower(vector).compile()
    start = time.perf_counter()
    value, grad = jax.block_until_ready(gradient(vector))
    out["gradient_s"] = time.perf_counter() - start
    out["rss_peak_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    start = time.perf_counter()
    forward_value = jax.block_until_ready(forward(vector))
    out["forward_s"] = time.perf_counter() - start
    out["value"] = float(value)
    out["forward_value"] = float(forward_value)
    out["gradient"] = [float(g) for g in np.asarray(grad)]
    return out


def swarm_forward(repeats: int = 15) -> dict:
    """The tuner's hot path with and without the segments: the tank scenario's 10,000-step
    swarm cost (50 particles), both traced in this process, timed round-robin."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import smcjax as sj
    from smcjax._sim import simulate as _simulate
    from smcjax._tuning.cost import make_cost

    scenario = sj.load_scenario(ROOT.parent / "examples" / "conical_tank_leak.toml")
    names = scenario.tuning.names
    lower = np.array([scenario.tuning.bounds[n][0] for n in names])
    upper = np.array([scenario.tuning.bounds[n][1] for n in names])
    vectors = jnp.asarray(
        lower + (upper - lower) * np.random.default_rng(0).random((50, len(names)))
    )
    compiled = {"checkpointed": jax.jit(jax.vmap(make_cost(scenario))).lower(vectors).compile()}
    saved, _simulate.CHECKPOINT_MIN_STEPS = _simulate.CHECKPOINT_MIN_STEPS, 10**9
    compiled["plain"] = jax.jit(jax.vmap(make_cost(scenario))).lower(vectors).compile()
    _simulate.CHECKPOINT_MIN_STEPS = saved
    costs = {label: np.asarray(fn(vectors)) for label, fn in compiled.items()}
    times = {label: [] for label in compiled}
    for _ in range(repeats):
        for label, fn in compiled.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(vectors))
            times[label].append(time.perf_counter() - start)
    return {
        "scenario": "examples/conical_tank_leak.toml",
        "particles": 50,
        "steps": sj.build_closed_loop(scenario)[3].num_steps,
        "bit_identical": bool(
            np.array_equal(costs["plain"], costs["checkpointed"], equal_nan=True)
        ),
        **{
            label: {"median_s": float(np.median(t)), "min_s": float(np.min(t))}
            for label, t in times.items()
        },
    }


def run_case(steps, corners, variant, run):
    proc = subprocess.run(
        [sys.executable, __file__, "--child", str(steps), str(corners), variant, str(int(run))],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main():
    import jax

    device = jax.devices()[0]
    rows = []
    for steps, corners, run_plain in CASES:
        row = {"steps": steps, "scenarios": max(corners, 1)}
        for variant in ("plain", "checkpointed"):
            run = run_plain or variant == "checkpointed"
            row[variant] = run_case(steps, corners, variant, run)
            print(steps, corners, variant, row[variant].get("rss_peak_bytes"), flush=True)
        plain, ckpt = row["plain"], row["checkpointed"]
        if "gradient" in plain:
            row["max_relative_gradient_difference"] = max(
                abs(a - b) / max(abs(a), 1e-300)
                for a, b in zip(plain["gradient"], ckpt["gradient"], strict=True)
            )
        row["checkpointed_value_equals_forward"] = ckpt["value"] == ckpt["forward_value"]
        rows.append(row)
    result = {
        "machine": {
            "device": f"{device.device_kind} ({device.platform})",
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "python": platform.python_version(),
            "jax": jax.__version__,
        },
        "scenario": "examples/pendulum_stabilisation.toml (t1 = steps x dt)",
        "cases": rows,
        "swarm_forward": swarm_forward(),
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "memory.json").write_text(json.dumps(result, indent=2) + "\n")
    render(result)


def render(result):
    """benchmarks/results/memory.md from the measurements (``--render`` redoes it from
    memory.json)."""
    rows = result["cases"]
    lines = [
        f"Device: {result['machine']['device']}; 1-minute load average "
        f"{result['machine']['load_average_1min']:.1f} on {result['machine']['cpu_count']} cores. "
        "Reverse-mode value and gradient of the tuning objective of "
        "examples/pendulum_stabilisation.toml (sampled RK4, dt = 1 ms), over its nominal "
        "plant or a robust grid of 4 corners (m, M +- 10 %). Each case in a fresh process; "
        "peak RSS includes the JAX runtime and compilation (the 'after compile' column). "
        "Cases marked 'not run' were compiled only, not run on this shared machine: XLA's "
        "estimate is what they would need (`smcjax refine` refuses a program whose estimate "
        "exceeds the free memory). Times are of one call after compilation, under the load "
        "shown: compare them within a row pair only.",
        "",
        "| steps | scenarios | scan | XLA estimate [MB] | peak RSS after compile [MB] | "
        "peak RSS after the gradient [MB] | gradient [s] | forward [s] | "
        "max rel. gradient difference |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        for variant in ("plain", "checkpointed"):
            r = row[variant]
            ran = "gradient_s" in r
            diff = row.get("max_relative_gradient_difference")
            lines.append(
                f"| {row['steps']:,} | {row['scenarios']} | {variant} | "
                f"{r['xla_estimate_bytes'] / MB:,.1f} | "
                f"{r['rss_after_compile_bytes'] / MB:,.0f} | "
                + (
                    f"{r['rss_peak_bytes'] / MB:,.0f} | {r['gradient_s']:.2f} | "
                    f"{r['forward_s']:.2f} | "
                    if ran
                    else "not run | | | "
                )
                + (f"{diff:.1e} |" if diff is not None and variant == "checkpointed" else " |")
            )
    swarm = result.get("swarm_forward")
    if swarm:
        plain, ckpt = swarm["plain"], swarm["checkpointed"]
        lines += [
            "",
            f"The tuner's forward hot path ({swarm['scenario']}, {swarm['particles']} particles "
            f"x {swarm['steps']:,} steps, round-robin): plain {1e3 * plain['median_s']:.1f} ms "
            f"median ({1e3 * plain['min_s']:.1f} min), checkpointed "
            f"{1e3 * ckpt['median_s']:.1f} ms ({1e3 * ckpt['min_s']:.1f}); ratio "
            f"{ckpt['median_s'] / plain['median_s']:.2f} by median, "
            f"{ckpt['min_s'] / plain['min_s']:.2f} by minimum; swarm costs bit-identical: "
            f"{swarm['bit_identical']}.",
        ]
    (ROOT / "results" / "memory.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        steps, corners, variant, run = sys.argv[2:6]
        print(json.dumps(child(int(steps), int(corners), variant, bool(int(run)))))
    elif len(sys.argv) > 1 and sys.argv[1] == "--render":
        render(json.loads((ROOT / "results" / "memory.json").read_text()))
    elif len(sys.argv) > 1 and sys.argv[1] == "--swarm":  # rerun the swarm table alone
        path = ROOT / "results" / "memory.json"
        result = json.loads(path.read_text())
        result["swarm_forward"] = swarm_forward()
        path.write_text(json.dumps(result, indent=2) + "\n")
        render(result)
    else:
        main()
