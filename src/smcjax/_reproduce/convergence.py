"""Case 7: MPSO (2.33)-(2.35) vs standard PSO (2.31) on the same problem, median and spread
over seeds."""

import numpy as np

from ..plot import plot_convergence
from .context import Context
from .laws import objective_text
from .report import Section, Table
from .runs import tune_seeds

KEY = "convergence"
# The problem: case 3's loop (its batched program is reused).
CASE, LAW = "Van der Pol tracking", "proposed PID-SMC"
ALGORITHMS = {"mpso": "MPSO (2.33)-(2.35), with r1, r2", "pso": "standard PSO (2.31)"}
STEPS = len(ALGORITHMS)
# "Converged": the best cost within this factor of the seed's final best.
WITHIN = 1.01


def summary(runs) -> dict:
    """Median and spread of the final best cost, and the iteration each seed first came
    within 1 % of its own final best."""
    final = runs.history[:, -1]
    reached = [int(np.argmax(h <= WITHIN * h[-1])) + 1 for h in runs.history]
    return {
        "final_median": float(np.median(final)),
        "final_min": float(final.min()),
        "final_max": float(final.max()),
        "final_q25": float(np.percentile(final, 25)),
        "final_q75": float(np.percentile(final, 75)),
        "iterations_to_1pct_median": float(np.median(reached)),
        "seeds": list(runs.seeds),
        "history_median": np.median(runs.history, axis=0),
        "best_gains": runs.gains[int(np.argmin(final))],
    }


def run(ctx: Context) -> Section:
    loop = ctx.loop(CASE, LAW)
    scenario = loop.scenario
    settings = ctx.settings
    seeds = tuple(range(settings.convergence_seeds))
    histories, results = {}, {}
    for algorithm, label in ALGORITHMS.items():
        runs = tune_seeds(loop.batch, settings, algorithm=algorithm, seeds=seeds)
        histories[label] = runs.history
        results[algorithm] = summary(runs)
        ctx.progress.advance(f"convergence: {algorithm}")
    section = Section(KEY, "Case 7: MPSO vs standard PSO convergence")
    section.text(
        f"The same problem for both: `{scenario.source}` (PID-SMC gains "
        f"{', '.join(scenario.tuning.names)}, objective {objective_text(scenario.tuning)}), "
        f"{settings.particles} particles in {settings.subswarms} subswarms, "
        f"{settings.iterations} iterations, seeds {seeds[0]}-{seeds[-1]}; the same velocity "
        "limit (0.2 of each range) and reflecting box for both. Each seed is the run of "
        "`smcjax.tune(scenario, algorithm=..., seed=...)`. MPSO follows the published "
        "schedules (w from 1 to 0.35, C1 = e^(-0.05 t), C2 = e^(0.05 t)/(1 + 0.05 e^(0.05 t)) "
        "growing to about 16 by iteration 90) with the random factors r1, r2 of (2.31); "
        "PSO has w from 0.9 to 0.4 and c1 = c2 = 1.49445.",
    )
    table = section.table(
        Table(
            "Final best cost over seeds",
            ["algorithm", "median", "min", "max", "25 %", "75 %", "iterations to 1 % (median)"],
            [],
        )
    )
    for algorithm, label in ALGORITHMS.items():
        r = results[algorithm]
        table.add(
            label,
            r["final_median"],
            r["final_min"],
            r["final_max"],
            r["final_q25"],
            r["final_q75"],
            r["iterations_to_1pct_median"],
        )
    section.data["summary"] = results
    plot_convergence(
        list(histories.values()),
        ctx.figure_path("convergence.png"),
        labels=list(histories),
        title="MPSO vs PSO on Van der Pol PID-SMC\n"
        f"median, interquartile and min-max band over {len(seeds)} seeds",
        ylabel=f"best {objective_text(scenario.tuning)}",
    )
    section.figure("convergence.png", "Best cost per iteration, median and spread over seeds.")
    mpso, pso = results["mpso"], results["pso"]
    better = "MPSO" if mpso["final_median"] < pso["final_median"] else "PSO"
    section.text(
        f"**Findings.** Median final cost {mpso['final_median']:.4g} (MPSO) against "
        f"{pso['final_median']:.4g} (PSO): {better} ends lower on this problem. MPSO reaches "
        f"1 % of its final value after {mpso['iterations_to_1pct_median']:.0f} iterations "
        f"(median), PSO after {pso['iterations_to_1pct_median']:.0f}. The thesis reports no "
        "convergence numbers; its claim is quicker optimisation by concentrating the swarm "
        "around the global best, which the growing C2 does (and, beyond iteration 29, only the "
        "velocity limit and the box keep it stable: docs/derivations.md, section MPSO).",
    )
    return section
