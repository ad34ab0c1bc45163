"""Design to specifications: ``[tuning] constraints`` on the Van der Pol tracking scenario.

1. What measuring the constraints costs the swarm: one vmapped evaluation of 50 particles
   with the plain cost and with the rank key of two constraints (interleaved repeats).
2. Issue 24's specification: settling_time <= 2 s and max_abs_u <= 30 (the thesis gains:
   5.1 s and 200) tuned with the test's small swarm and with the default MPSO swarm, each
   result checked by a fresh ``simulate``; then refined (100 Adam steps), the constraints
   kept. With max_abs_u <= 0.1 the tune is infeasible and names the constraint.

Writes benchmarks/results/constraints.json and constraints.md.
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
from smcjax._spec.schema import infeasible_line, scenario_from_dict
from smcjax._tuning.cost import _batched_cost, make_cost

ROOT = Path(__file__).resolve().parent
VDP = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
SPEC = {"settling_time": 2.0, "max_abs_u": 30.0}
REPEATS = 20
PARTICLES = 50
SWARMS = {
    "test swarm (10 x 10)": dict(particles=10, subswarms=2, iterations=10, seed=0),
    "default MPSO (50 x 90)": dict(particles=50, subswarms=5, iterations=90, seed=0),
}
REFINE_STEPS = 100


def constrained(scenario, constraints):
    data = scenario.to_dict()
    data["tuning"]["constraints"] = constraints
    return scenario_from_dict(data, source=scenario.source)


def simulated(scenario, gains) -> dict:
    system, params, x0, config = sj.build_closed_loop(scenario)
    metrics = sj.simulate(system, gains, params, x0, config, save_trace=False).metrics
    return {k: float(metrics[k]) for k in ("ise", "settling_time", "max_abs_u")}


def evaluation_cost(scenario, spec_scenario) -> dict:
    """Median and minimum seconds of one 50-particle evaluation, plain and constrained."""
    rng = np.random.default_rng(0)
    names = scenario.tuning.names
    lo = np.array([scenario.tuning.bounds[n][0] for n in names])
    hi = np.array([scenario.tuning.bounds[n][1] for n in names])
    vectors = jnp.asarray(lo + (hi - lo) * rng.random((PARTICLES, len(names))))
    costs = {
        "plain cost": make_cost(scenario),
        "rank key, 2 constraints": make_cost(spec_scenario),
    }
    times = {label: [] for label in costs}
    for cost in costs.values():
        jax.block_until_ready(_batched_cost(cost, vectors))
    for _ in range(REPEATS):
        for label, cost in costs.items():
            start = time.perf_counter()
            jax.block_until_ready(_batched_cost(cost, vectors))
            times[label].append(time.perf_counter() - start)
    rows = {
        label: {"median_s": float(np.median(t)), "min_s": float(np.min(t))}
        for label, t in times.items()
    }
    base = rows["plain cost"]
    for row in rows.values():
        row["vs_plain"] = row["median_s"] / base["median_s"]
        row["vs_plain_min"] = row["min_s"] / base["min_s"]
    return rows


def main():
    device = jax.devices()[0]
    scenario = sj.load_scenario(VDP)
    spec = constrained(scenario, SPEC)
    thesis = simulated(scenario, scenario.controller.gains)
    evaluation = evaluation_cost(scenario, spec)
    tunes = []
    for label, swarm in SWARMS.items():
        result = sj.tune(spec, **swarm)
        check = simulated(spec, result.gains)
        refined = sj.refine(result.to_json(), steps=REFINE_STEPS)
        after = simulated(spec, refined.gains)
        tunes.append(
            {
                "swarm": label,
                **swarm,
                "feasible": result.feasible,
                "constraints": result.constraints,
                "cost": result.cost,
                "simulate": check,
                "meets_in_simulate": check["settling_time"] <= 2.0 and check["max_abs_u"] <= 30,
                "tune_s": result.timing["compile_s"] + result.timing["run_s"],
                "refined": {
                    "feasible": refined.feasible,
                    "cost": refined.final_cost,
                    "best_step": refined.best_step,
                    "simulate": after,
                },
            }
        )
    impossible = sj.tune(
        constrained(scenario, {**SPEC, "max_abs_u": 0.1}), **SWARMS["test swarm (10 x 10)"]
    )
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
        "thesis_gains": thesis,
        "evaluation_50_particles": evaluation,
        "specification": SPEC,
        "tunes": tunes,
        "max_abs_u_0.1": {
            "feasible": impossible.feasible,
            "line": infeasible_line(impossible.constraints),
            "constraints": impossible.constraints,
        },
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "constraints.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"Device: {result['machine']['device']}; 1-minute load average "
        f"{result['machine']['load_average_1min']:.1f} on {os.cpu_count()} cores. Van der Pol "
        "tracking (examples/van_der_pol_tracking.toml, 1000 RK4 steps); the thesis gains: "
        f"settling time {thesis['settling_time']:.3g} s, max |u| {thesis['max_abs_u']:.4g}, "
        f"ISE {thesis['ise']:.4g}.",
        "",
        f"One evaluation of {PARTICLES} particles ({REPEATS} interleaved repeats):",
        "",
        "| cost | median [ms] | vs plain | min [ms] | vs plain (min) |",
        "|---|---|---|---|---|",
    ]
    for label, row in evaluation.items():
        lines.append(
            f"| {label} | {1e3 * row['median_s']:.2f} | {row['vs_plain']:.2f} | "
            f"{1e3 * row['min_s']:.2f} | {row['vs_plain_min']:.2f} |"
        )
    lines += [
        "",
        "Constraints settling_time <= 2 s and max_abs_u <= 30, seed 0, each result checked by "
        f"`simulate`, then {REFINE_STEPS} Adam steps of `refine`:",
        "",
        "| swarm | feasible | settling time [s] | max \\|u\\| | ISE | tune [s] | refined: "
        "feasible, settling time, max \\|u\\|, ISE |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in tunes:
        s, r = t["simulate"], t["refined"]
        lines.append(
            f"| {t['swarm']} | {t['feasible']} | {s['settling_time']:.3g} | "
            f"{s['max_abs_u']:.4g} | {s['ise']:.4g} | {t['tune_s']:.1f} | {r['feasible']}, "
            f"{r['simulate']['settling_time']:.3g}, {r['simulate']['max_abs_u']:.4g}, "
            f"{r['simulate']['ise']:.4g} |"
        )
    lines += ["", f"max_abs_u <= 0.1 (test swarm): `{result['max_abs_u_0.1']['line']}`"]
    (out / "constraints.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
