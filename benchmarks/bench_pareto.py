"""Pareto fronts (issue 24): ``smcjax tune --pareto ise,chattering`` on the Van der Pol
tracking scenario with the default MOPSO swarm (50 particles x 90 iterations, archive 100).

For seeds 0, 1 and 2: the number of non-dominated points, how many are better than the
thesis's gains (the scenario's own) in both objectives, the largest relative difference
between a point's objectives and ``simulate`` of its gains, and the times; then the same front
under the constraints settling_time <= 2 s and max_abs_u <= 30 (constrained domination), each
point checked in ``simulate``.

Writes benchmarks/results/pareto.json and pareto.md.
"""

import json
import os
import platform
from pathlib import Path

import jax

import smcjax as sj
from smcjax._spec.schema import scenario_from_dict

ROOT = Path(__file__).resolve().parent
VDP = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
OBJECTIVES = ("ise", "chattering")
SEEDS = (0, 1, 2)
SWARM = dict(particles=50, iterations=90)
SPEC = {"settling_time": 2.0, "max_abs_u": 30.0}


def simulated(scenario, gains) -> dict:
    system, params, x0, config = sj.build_closed_loop(scenario.replace(gains=gains))
    metrics = sj.simulate(system, gains, params, x0, config, save_trace=False).metrics
    return {k: float(metrics[k]) for k in (*OBJECTIVES, *SPEC)}


def summary(scenario, result) -> dict:
    own = result.scenario_point
    worst = 0.0
    meets = True
    for point in result.points:
        check = simulated(scenario, point["gains"])
        for name in OBJECTIVES:
            value = point["objectives"][name]
            worst = max(worst, abs(value - check[name]) / abs(check[name]))
        meets = meets and all(check[k] <= bound for k, bound in SPEC.items())
    better = [p for p in result.points if all(p["objectives"][k] < own[k] for k in OBJECTIVES)]
    return {
        "points": len(result.points),
        "better_than_thesis_in_both": len(better),
        "worst_relative_difference_to_simulate": worst,
        "meets_the_specification_in_simulate": meets,
        "range": {
            k: [
                min(p["objectives"][k] for p in result.points),
                max(p["objectives"][k] for p in result.points),
            ]
            for k in OBJECTIVES
        },  # fmt: skip
        "feasible": result.feasible,
        "compile_s": result.timing["compile_s"],
        "run_s": result.timing["run_s"],
        "rollouts": result.timing["rollouts"],
    }


def main():
    device = jax.devices()[0]
    scenario = sj.load_scenario(VDP)
    thesis = simulated(scenario, scenario.controller.gains)
    fronts = {}
    for seed in SEEDS:
        result = sj.tune_pareto(scenario, OBJECTIVES, seed=seed, **SWARM)
        fronts[seed] = summary(scenario, result)
    data = scenario.to_dict()
    data["tuning"]["constraints"] = SPEC
    spec = scenario_from_dict(data, source=scenario.source)
    constrained = summary(spec, sj.tune_pareto(spec, OBJECTIVES, seed=0, **SWARM))
    result = {
        "machine": {
            "device": f"{device.device_kind} ({device.platform})",
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "python": platform.python_version(),
            "jax": jax.__version__,
        },
        "objectives": list(OBJECTIVES),
        "swarm": {**SWARM, "archive_size": 100, "algorithm": "mopso"},
        "thesis_gains": thesis,
        "fronts": fronts,
        "constrained": {"specification": SPEC, "seed": 0, **constrained},
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "pareto.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"Device: {result['machine']['device']}; 1-minute load average "
        f"{result['machine']['load_average_1min']:.1f} on {os.cpu_count()} cores. Van der Pol "
        "tracking (examples/van_der_pol_tracking.toml, 1000 RK4 steps), `tune --pareto "
        "ise,chattering`, MOPSO 50 x 90, archive 100; the thesis gains: ISE "
        f"{thesis['ise']:.4g}, chattering {thesis['chattering']:.4g}.",
        "",
        "| seed | points | better than the thesis in both | worst relative difference to "
        "`simulate` | ISE range | chattering range | compile [s] | run [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = [(str(seed), front) for seed, front in fronts.items()]
    rows.append((f"0, settling_time <= {SPEC['settling_time']:g}, max_abs_u <= "
                 f"{SPEC['max_abs_u']:g}", constrained))  # fmt: skip
    for label, f in rows:
        ise, chat = f["range"]["ise"], f["range"]["chattering"]
        lines.append(
            f"| {label} | {f['points']} | {f['better_than_thesis_in_both']} | "
            f"{f['worst_relative_difference_to_simulate']:.2g} | {ise[0]:.4g} .. {ise[1]:.4g} | "
            f"{chat[0]:.4g} .. {chat[1]:.4g} | {f['compile_s']:.1f} | {f['run_s']:.2f} |"
        )
    lines += [
        "",
        f"Constrained front: feasible {constrained['feasible']}, every point meets the "
        f"specification in `simulate`: {constrained['meets_the_specification_in_simulate']}.",
    ]
    (out / "pareto.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
