"""Monte Carlo validation of robust tuning (issue 24, section 3).

Chapter 3's pendulum stabilisation (examples/pendulum_stabilisation.toml: 3 s of 1 kHz
sampled RK4, the pulse at 1 s) with the pendulum mass m +-10 %. The PID-SMC is tuned twice
with the same MPSO swarm and seed: on the nominal plant, and on the CVaR (level 0.8) of a
20-sample Latin-hypercube grid of the mass box (the controller's model keeps the nominal
mass). Both gain vectors are then validated by ``smcjax.validate`` on 1000 held-out draws,
uniform in the same box (the validation seed stream, apart from the grid's and the swarm's
seeds), and the 95th percentiles of their costs compared. Repeated for several swarm seeds.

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


def main() -> None:
    base = sj.load_scenario(PENDULUM)
    data = base.to_dict()
    data["robust"] = ROBUST
    scenario = scenario_from_dict(data, source=base.source)
    rows = []
    for seed in SEEDS:
        row = {"seed": seed}
        costs = {}
        for label, cost_fn in (("nominal", None), ("cvar", sj.robust_cost(scenario))):
            start = time.perf_counter()
            tuned = sj.tune(scenario, seed=seed, cost_fn=cost_fn, devices=1, **SWARM)
            tune_s = time.perf_counter() - start
            start = time.perf_counter()
            check = sj.validate(scenario.replace(gains=tuned.gains), samples=SAMPLES, seed=0)
            summary = check.summary()
            costs[label] = check.cost
            row[label] = {
                "gains": tuned.gains,
                "tuned_cost": tuned.cost,
                "tune_s": tune_s,
                "validate_s": time.perf_counter() - start,
                "cost": summary["cost"],
                "diverged": summary["diverged"],
            }
        # The same draws (one seed): the comparison is paired, draw by draw.
        row["cvar_better_fraction"] = float(np.mean(costs["cvar"] < costs["nominal"]))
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
        "steps), pendulum mass m +-10 %. MPSO "
        f"{SWARM['particles']} particles x {SWARM['iterations']} iterations; the robust tune "
        f"minimises the CVaR at 0.8 of {ROBUST['samples']} Latin-hypercube masses. Both "
        f"validated on {SAMPLES} held-out draws of m uniform in the box (`smcjax.validate`, "
        "seed 0).",
        "",
        "| swarm seed | tuned on | tuned cost | p5 | p50 | p95 | max | diverged | tune [s] |"
        " draws where cvar is cheaper |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        for label in ("nominal", "cvar"):
            r = row[label]
            c = r["cost"]
            lines.append(
                f"| {row['seed']} | {label} | {r['tuned_cost']:.6g} | {c['p5']:.6g} | "
                f"{c['p50']:.6g} | {c['p95']:.6g} | {c['max']:.6g} | {r['diverged']} | "
                f"{r['tune_s']:.1f} | "
                + (f"{100 * row['cvar_better_fraction']:.1f} % |" if label == "cvar" else " |")
            )
    lower = sum(row["cvar"]["cost"]["p95"] < row["nominal"]["cost"]["p95"] for row in rows)
    lines += ["", f"The CVaR-tuned gains have the lower p95 for {lower} of {len(rows)} seeds."]
    (results / "validate.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
