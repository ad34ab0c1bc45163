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
fraction of draws on which the CVaR gains cost less is reported too. Repeated for several
swarm seeds.

Writes benchmarks/results/validate.json and validate.md.
"""

import json
import os
import platform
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


def main() -> None:
    base = sj.load_scenario(PENDULUM)
    data = base.to_dict()
    data["robust"] = ROBUST
    scenario = scenario_from_dict(data, source=base.source)
    rows = []
    for seed in SEEDS:
        row = {"seed": seed}
        for stage in ("tuned", "refined"):
            row[stage] = {}
        costs = {"tuned": {}, "refined": {}}
        for label, cost_fn in (("nominal", None), ("cvar", sj.robust_cost(scenario))):
            start = time.perf_counter()
            tuned = sj.tune(scenario, seed=seed, cost_fn=cost_fn, devices=1, **SWARM)
            tune_s = time.perf_counter() - start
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
        for stage in ("tuned", "refined"):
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
    results = ROOT / "results"
    (results / "validate.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = [
        f"Device: {out['device']}; 1-minute load average {out['load']:.1f} on {out['cores']} "
        "cores. Pendulum stabilisation (examples/pendulum_stabilisation.toml, 3000 sampled RK4 "
        f"steps), pendulum mass m +-10 %. MPSO {SWARM['particles']} particles x "
        f"{SWARM['iterations']} iterations, then {REFINE_STEPS} Adam steps of `refine` on the "
        f"same objective; the robust objective is the CVaR at 0.8 of {ROBUST['samples']} "
        f"Latin-hypercube masses. Every gain vector validated on the same {SAMPLES} held-out "
        "draws of m uniform in the box (`smcjax.validate`, seed 0); costs are ISE + 1e-6 x "
        "chattering.",
        "",
        "| swarm seed | stage | tuned on | objective | p5 | p50 | p95 | max | diverged | "
        "time [s] | draws where cvar is cheaper |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        for stage in ("tuned", "refined"):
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
    for stage in ("tuned", "refined"):
        lower = sum(
            row[stage]["cvar"]["cost"]["p95"] < row[stage]["nominal"]["cost"]["p95"]
            for row in rows
        )
        lines.append(
            f"{stage}: the CVaR gains have the lower p95 for {lower} of {len(rows)} seeds."
        )
    (results / "validate.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
