"""The optimisers on analytic functions: the tables of docs/optimisers.md.

5-D sphere in [-5, 5]^5 and 2-D Rosenbrock in [-2, 2]^2, 50 particles, 90 iterations, seeds
0-49 (``jax.random.key(seed)``), boundary "reflect" and velocity limit 0.2 of the range unless
a row says otherwise; every row is one jitted call vmapped over the seeds. Per row: the best
value after 10 iterations (median over seeds), the final best (median and max), the last
iteration (1-based) at which the best improved (median), and for Rosenbrock the distance of
the final best to the optimum (1, 1) (median).

Writes benchmarks/results/optimisers.json and optimisers.md.
"""

import json
import os
import platform
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from smcjax.optim import MPSO, PSO, Bounds

ROOT = Path(__file__).resolve().parent
PARTICLES, ITERATIONS, SEEDS = 50, 90, 50
# The Rosenbrock table keeps the velocity-limit row with r1, r2 only.
ROSENBROCK_ROWS = (
    "PSO, 5 subswarms",
    "PSO, 1 swarm (gbest)",
    "MPSO as printed (no r1, r2)",
    "MPSO with r1, r2",
    "MPSO with r1, r2, `velocity_limit=0.05`",
)


def sphere(x):
    return jnp.sum(x**2, axis=-1)


def rosenbrock(x):
    return jnp.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=-1)


def optimisers(bounds):
    common = dict(num_particles=PARTICLES, num_iterations=ITERATIONS, bounds=bounds)
    return {
        "PSO, 5 subswarms": PSO(num_subswarms=5, **common),
        "PSO, 1 swarm (gbest)": PSO(num_subswarms=1, **common),
        "MPSO as printed (no r1, r2)": MPSO(num_subswarms=5, random_factors=False, **common),
        "MPSO with r1, r2": MPSO(num_subswarms=5, random_factors=True, **common),
        'MPSO as printed, `boundary="clip"`': MPSO(
            num_subswarms=5, random_factors=False, boundary="clip", **common
        ),
        "MPSO as printed, `velocity_limit=0.05`": MPSO(
            num_subswarms=5, random_factors=False, velocity_limit=0.05, **common
        ),
        "MPSO with r1, r2, `velocity_limit=0.05`": MPSO(
            num_subswarms=5, random_factors=True, velocity_limit=0.05, **common
        ),
    }


def run(optimiser, fitness):
    def one(seed):
        state, history = optimiser.run(jax.random.key(seed), fitness)
        return state.best_position, history

    best, history = jax.jit(jax.vmap(one))(jnp.arange(SEEDS))
    history = np.asarray(history)
    improved = np.diff(history, axis=1) < 0
    last = np.where(improved.any(axis=1), ITERATIONS - np.argmax(improved[:, ::-1], axis=1), 1)
    return {
        "best_after_10_median": float(np.median(history[:, 9])),
        "final_median": float(np.median(history[:, -1])),
        "final_max": float(np.max(history[:, -1])),
        "last_improvement_median": float(np.median(last)),
        "best_position": np.asarray(best),
    }


def main():
    problems = {
        "sphere": (sphere, Bounds(-5.0 * np.ones(5), 5.0 * np.ones(5))),
        "rosenbrock": (rosenbrock, Bounds(-2.0 * np.ones(2), 2.0 * np.ones(2))),
    }
    results = {}
    for problem, (fitness, bounds) in problems.items():
        rows = {}
        for label, optimiser in optimisers(bounds).items():
            if problem == "rosenbrock" and label not in ROSENBROCK_ROWS:
                continue
            row = run(optimiser, fitness)
            best = row.pop("best_position")
            if problem == "rosenbrock":
                row["distance_to_optimum_median"] = float(
                    np.median(np.linalg.norm(best - 1.0, axis=1))
                )
            rows[label] = row
        results[problem] = rows

    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    machine = {
        "processor": platform.processor(),
        "python": platform.python_version(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "jax": jax.__version__,
    }
    document = {
        "machine": machine,
        "particles": PARTICLES,
        "iterations": ITERATIONS,
        "seeds": SEEDS,
        "results": results,
    }
    (out / "optimisers.json").write_text(json.dumps(document, indent=2) + "\n")
    lines = [
        f"{PARTICLES} particles, {ITERATIONS} iterations, seeds 0-{SEEDS - 1}, reflect and "
        "velocity limit 0.2 of the range unless stated.",
        "",
        "| 5-D sphere in [-5, 5]^5 | best after 10 (median) | final median | final max "
        "| last improvement (median) |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, r in results["sphere"].items():
        lines.append(
            f"| {label} | {r['best_after_10_median']:.2g} | {r['final_median']:.2g} | "
            f"{r['final_max']:.2g} | {r['last_improvement_median']:g} |"
        )
    lines += [
        "",
        "| 2-D Rosenbrock in [-2, 2]^2 | final median | final max "
        "| distance of the best to (1, 1), median |",
        "|---|---:|---:|---:|",
    ]
    for label, r in results["rosenbrock"].items():
        lines.append(
            f"| {label} | {r['final_median']:.2g} | {r['final_max']:.2g} | "
            f"{r['distance_to_optimum_median']:.2g} |"
        )
    (out / "optimisers.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
