"""What does gradient refinement cost, and what does it buy after an MPSO tune?

1. The cost of one gradient of the tuning objective over one forward rollout of the same
   objective, for plain reverse mode (``jax.value_and_grad``, smcjax.refine's default) and
   the refiner's forward mode, on the Van der Pol scenario (examples/van_der_pol_tracking.toml:
   T = 10 s, dt = 0.01, 1000 RK4 steps, 5 gains; target: at most 4x), the tank (10,000 steps)
   and the cart-pole (3000 steps).
2. For every thesis scenario in examples/ with a [tuning] table: ``smcjax.tune`` (MPSO,
   moderate swarm), then ``smcjax.refine`` from its gains; the cost before and after.

Writes benchmarks/results/refine.json and refine.md. Runs on any JAX backend; the device is
printed and recorded.
"""

import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import smcjax as sj
from smcjax._tuning.cost import make_cost
from smcjax._tuning.refine import forward_mode

ROOT = Path(__file__).resolve().parent
EXAMPLES = ROOT.parent / "examples"
REPEATS = 30
SWARM = dict(particles=30, subswarms=5, iterations=30, seed=0)
REFINE_STEPS = 100
GRADIENT_SCENARIOS = (
    "van_der_pol_tracking.toml",
    "conical_tank_leak.toml",
    "cart_pole_swing_up.toml",
)


def interleaved_times(variants: dict, arg, repeats=REPEATS) -> dict:
    """First call (with compilation), median and minimum time of each variant, in seconds.

    The variants are timed in turn within each repeat, so that a change of machine load
    during the run affects them alike. On a shared machine the minimum is the better estimate
    of the uncontended time (a longer call is more likely to be preempted).
    """
    first, times = {}, {label: [] for label in variants}
    for label, fn in variants.items():
        start = time.perf_counter()
        jax.block_until_ready(fn(arg))
        first[label] = time.perf_counter() - start
    for _ in range(repeats):
        for label, fn in variants.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(arg))
            times[label].append(time.perf_counter() - start)
    return {
        label: {
            "first_call_s": first[label],
            "median_s": float(np.median(times[label])),
            "min_s": float(np.min(times[label])),
        }
        for label in variants
    }


def gradient_ratio(scenario):
    cost = make_cost(scenario)
    vector = jnp.asarray([scenario.controller.gains[n] for n in scenario.tuning.names])
    variants = {
        "forward rollout": jax.jit(cost),
        "gradient, forward mode": jax.jit(jax.value_and_grad(forward_mode(cost))),
        "gradient, reverse mode": jax.jit(jax.value_and_grad(cost)),
    }
    rows = interleaved_times(variants, vector)
    forward = rows["forward rollout"]
    for row in rows.values():
        row["vs_forward"] = row["median_s"] / forward["median_s"]
        row["vs_forward_min"] = row["min_s"] / forward["min_s"]
    grads = [np.asarray(variants[k](vector)[1]) for k in list(variants)[1:]]
    return rows, float(np.max(np.abs(grads[0] - grads[1]) / np.abs(grads[1])))


def tune_then_refine(path):
    scenario = sj.load_scenario(path)
    tuned = sj.tune(scenario, **SWARM)
    refined = sj.refine(tuned.to_json(), steps=REFINE_STEPS)
    try:  # the same refinement from the scenario's own (the thesis's) gains, for scale
        own = sj.refine(scenario, steps=REFINE_STEPS)
        from_own = {"start_cost": own.start_cost, "refined_cost": own.final_cost}
    except sj.ConfigError as err:  # e.g. a gain outside its bounds
        from_own = {"skipped": str(err)}
    return {
        "scenario": f"examples/{path.name}",
        "controller": scenario.controller.name,
        "steps_per_rollout": tuned.timing["steps_per_rollout"],
        "tuned_cost": tuned.cost,
        "refined_cost": refined.final_cost,
        "reduction_percent": 100.0 * (1.0 - refined.final_cost / refined.start_cost),
        "best_step": refined.best_step,
        "tune_s": tuned.timing["compile_s"] + tuned.timing["run_s"],
        "refine_compile_s": refined.timing["compile_s"],
        "refine_run_s": refined.timing["run_s"],
        "tuned_gains": tuned.gains,
        "refined_gains": refined.gains,
        "from_scenario_gains": from_own,
    }


def main():
    device = jax.devices()[0]
    print(f"device: {device.device_kind} ({device.platform}), {jax.device_count()} device(s)")
    gradients = []
    for name in GRADIENT_SCENARIOS:
        scenario = sj.load_scenario(EXAMPLES / name)
        ratio, mode_difference = gradient_ratio(scenario)
        gradients.append(
            {
                "scenario": f"examples/{name}",
                "steps": sj.build_closed_loop(scenario)[3].num_steps,
                "gains": len(scenario.tuning.names),
                "variants": ratio,
                "max_relative_difference_forward_vs_reverse": mode_difference,
            }
        )
    examples = sorted(p for p in EXAMPLES.glob("*.toml") if sj.load_scenario(p).tuning.bounds)
    refinements = [tune_then_refine(path) for path in examples]
    result = {
        "machine": {
            "device": f"{device.device_kind} ({device.platform})",
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "python": platform.python_version(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "jax": jax.__version__,
        },
        "gradient_vs_forward": gradients,
        "mpso_then_refine": {
            "swarm": SWARM,
            "refine": {"steps": REFINE_STEPS, "optimizer": "adam", "gradient": "reverse"},
            "scenarios": refinements,
        },
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "refine.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"Device: {result['machine']['device']}; 1-minute load average "
        f"{result['machine']['load_average_1min']:.1f} on {os.cpu_count()} cores.",
        "",
        "Gradient of the objective (value and gradient) vs one forward rollout "
        f"(interleaved, {REPEATS} repeats):",
        "",
        "| scenario | steps | gains | evaluation | median [ms] | vs forward | min [ms] "
        "| vs forward (min) | first call (compile) [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for g in gradients:
        for label, row in g["variants"].items():
            lines.append(
                f"| {g['scenario']} | {g['steps']} | {g['gains']} | {label} | "
                f"{1e3 * row['median_s']:.2f} | {row['vs_forward']:.2f} | "
                f"{1e3 * row['min_s']:.2f} | {row['vs_forward_min']:.2f} | "
                f"{row['first_call_s']:.2f} |"
            )
    lines += [
        "",
        f"MPSO ({SWARM['particles']} particles x {SWARM['iterations']} iterations, seed "
        f"{SWARM['seed']}), then {REFINE_STEPS} Adam steps of refinement:",
        "",
        "| scenario | steps/rollout | MPSO cost | refined cost | reduction | "
        "refine compile + run [s] | from the scenario's gains: cost -> refined |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in refinements:
        own = r["from_scenario_gains"]
        own_text = (
            f"{own['start_cost']:.6g} -> {own['refined_cost']:.6g}"
            if "start_cost" in own
            else "(outside the bounds)"
        )
        lines.append(
            f"| {r['scenario']} | {r['steps_per_rollout']} | {r['tuned_cost']:.6g} | "
            f"{r['refined_cost']:.6g} | {r['reduction_percent']:.3f} % | "
            f"{r['refine_compile_s']:.1f} + {r['refine_run_s']:.2f} | {own_text} |"
        )
    (out / "refine.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
