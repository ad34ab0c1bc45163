"""Monte Carlo validation of robust tuning (issue 24, section 3).

Chapter 3's pendulum stabilisation (examples/pendulum_stabilisation.toml: 3 s of 1 kHz
sampled RK4, the pulse at 1 s) with the pendulum mass m +-10 %. The PID-SMC is tuned twice
with the same MPSO swarm and seed: on the nominal plant, and on the CVaR (level 0.8) of a
20-sample Latin-hypercube grid of the mass box (the controller's model keeps the nominal
mass). Each result is then refined (``smcjax.refine``, Adam) on its own objective, so that
both sit at the bottom of their basins and the comparison is less one of the swarm's luck.
Every gain vector is validated by ``smcjax.validate`` on the same 1000 held-out draws,
uniform in the same box (the validation seed stream, apart from the grid's and the swarm's
seeds), and the 95th percentiles of their costs compared; the draws being the same, the
fraction of draws on which the CVaR gains cost less is reported too. A third comparison
takes the swarm's luck out: the nominal tune's gains refined on the CVaR ("same start")
against the same gains refined nominally. Repeated for several swarm seeds.

Writes benchmarks/results/validate.json and validate.md (``--report``: validate.md again
from validate.json).
"""

import json
import os
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

import smcjax as sj
from smcjax._spec.schema import scenario_from_dict

ROOT = Path(__file__).resolve().parent
PENDULUM = ROOT.parent / "examples" / "pendulum_stabilisation.toml"
ROBUST = {"vary": {"m": 0.1}, "method": "lhs", "samples": 20, "seed": 0, "aggregate": "cvar",
          "cvar_level": 0.8}  # fmt: skip
SWARM = dict(particles=50, subswarms=5, iterations=90)  # the default MPSO swarm
SEEDS = (0, 1, 2, 3)
SAMPLES = 1000
REFINE_STEPS = 100
STAGES = ("tuned", "refined", "same start")


def main() -> None:
    base = sj.load_scenario(PENDULUM)
    data = base.to_dict()
    data["robust"] = ROBUST
    scenario = scenario_from_dict(data, source=base.source)
    rows = []
    for seed in SEEDS:
        row = {"seed": seed}
        for stage in STAGES:
            row[stage] = {}
        costs = {stage: {} for stage in STAGES}
        robust = sj.robust_cost(scenario)
        tuned_nominal = None
        for label, cost_fn in (("nominal", None), ("cvar", robust)):
            start = time.perf_counter()
            tuned = sj.tune(scenario, seed=seed, cost_fn=cost_fn, devices=1, **SWARM)
            tune_s = time.perf_counter() - start
            tuned_nominal = tuned_nominal or tuned.gains
            start = time.perf_counter()
            refined = sj.refine(
                scenario.replace(gains=tuned.gains), steps=REFINE_STEPS, cost_fn=cost_fn
            )
            refine_s = time.perf_counter() - start
            for stage, gains, cost, seconds in (
                ("tuned", tuned.gains, tuned.cost, tune_s),
                ("refined", refined.gains, refined.final_cost, refine_s),
            ):
                check = sj.validate(scenario.replace(gains=gains), samples=SAMPLES, seed=0)
                summary = check.summary()
                costs[stage][label] = check.cost
                row[stage][label] = {
                    "gains": gains,
                    "objective": cost,
                    "seconds": seconds,
                    "cost": summary["cost"],
                    "diverged": summary["diverged"],
                }
        # The swarm's luck taken out: the CVaR refined from the nominal tune's gains, against
        # the nominal refinement of the same gains.
        start = time.perf_counter()
        same = sj.refine(scenario.replace(gains=tuned_nominal), steps=REFINE_STEPS, cost_fn=robust)
        seconds = time.perf_counter() - start
        check = sj.validate(scenario.replace(gains=same.gains), samples=SAMPLES, seed=0)
        costs["same start"] = {"nominal": costs["refined"]["nominal"], "cvar": check.cost}
        row["same start"] = {
            "nominal": row["refined"]["nominal"],
            "cvar": {
                "gains": same.gains,
                "objective": same.final_cost,
                "seconds": seconds,
                "cost": check.summary()["cost"],
                "diverged": check.summary()["diverged"],
            },
        }
        for stage in STAGES:
            # The same draws (one seed): the comparison is paired, draw by draw.
            c = costs[stage]
            row[stage]["cvar_better_fraction"] = float(np.mean(c["cvar"] < c["nominal"]))
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = {
        "device": f"{jax.devices()[0].platform} ({platform.processor() or platform.machine()})",
        "load": os.getloadavg()[0],
        "cores": os.cpu_count(),
        "swarm": SWARM,
        "robust": ROBUST,
        "samples": SAMPLES,
        "rows": rows,
    }
    (ROOT / "results" / "validate.json").write_text(json.dumps(out, indent=2) + "\n")
    write_report(out)


def write_report(out: dict) -> None:
    """results/validate.md from the measurements (``--report``: from validate.json)."""
    rows = out["rows"]
    lines = [
        f"Device: {out['device']}; 1-minute load average {out['load']:.1f} on {out['cores']} "
        "cores. Pendulum stabilisation (examples/pendulum_stabilisation.toml, 3000 sampled RK4 "
        f"steps), pendulum mass m +-10 %. MPSO {SWARM['particles']} particles x "
        f"{SWARM['iterations']} iterations, then {REFINE_STEPS} Adam steps of `refine` on the "
        f"same objective; the robust objective is the CVaR at 0.8 of {ROBUST['samples']} "
        f"Latin-hypercube masses. Every gain vector validated on the same {SAMPLES} held-out "
        "draws of m uniform in the box (`smcjax.validate`, seed 0); costs are ISE + 1e-6 x "
        "chattering. Stage `same start`: the nominal tune's gains refined on each objective "
        "(its nominal row is the `refined` nominal row).",
        "",
        "| swarm seed | stage | tuned on | objective | p5 | p50 | p95 | max | diverged | "
        "time [s] | draws where cvar is cheaper |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        for stage in STAGES:
            for label in ("nominal", "cvar"):
                r = row[stage][label]
                c = r["cost"]
                better = row[stage]["cvar_better_fraction"]
                lines.append(
                    f"| {row['seed']} | {stage} | {label} | {r['objective']:.6g} | "
                    f"{c['p5']:.6g} | {c['p50']:.6g} | {c['p95']:.6g} | {c['max']:.6g} | "
                    f"{r['diverged']} | {r['seconds']:.1f} | "
                    + (f"{100 * better:.1f} % |" if label == "cvar" else " |")
                )
    lines.append("")
    met = True
    for stage in STAGES:
        lower = sum(
            row[stage]["cvar"]["cost"]["p95"] < row[stage]["nominal"]["cost"]["p95"]
            for row in rows
        )
        met = met and lower == len(rows)
        gaps = [
            100 * (1 - row[stage]["cvar"]["cost"]["p95"] / row[stage]["nominal"]["cost"]["p95"])
            for row in rows
        ]
        lines.append(
            f"- {stage}: the CVaR gains have the lower p95 for {lower} of {len(rows)} seeds "
            f"(p95 lower by {', '.join(f'{g:+.3f}' for g in gaps)} %)."
        )
    spread = [
        100 * (row["tuned"][label]["cost"]["max"] / row["tuned"][label]["cost"]["p5"] - 1)
        for row in rows
        for label in ("nominal", "cvar")
    ]
    lines += [
        "",
        'Done-when (issue 24: gains tuned with `aggregate = "cvar"` have a lower '
        "95th-percentile cost on 1000 held-out `validate` samples than nominally tuned gains): "
        f"**{'met' if met else 'NOT met for every seed'}**. The mass moves every gain "
        f"vector's cost by about the same {min(spread):.1f} to {max(spread):.1f} % "
        "(p5 to max), so the nominal and the CVaR optima nearly coincide on this scenario, and "
        "the p95 differences are of the order of the differences between swarm seeds.",
    ]
    (ROOT / "results" / "validate.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    if "--report" in sys.argv[1:]:
        write_report(json.loads((ROOT / "results" / "validate.json").read_text()))
    else:
        main()
