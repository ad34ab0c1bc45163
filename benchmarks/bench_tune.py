"""Benchmarks 2 and 4 of the tuner, on the thesis's Van der Pol PID-SMC scenario
(T = 10 s, dt = 0.01 s, rk4, float64, 50 particles, 90 iterations).

2. A whole 50 x 90 MPSO tune through ``smcjax.tune``: warm run time (compilation excluded,
   as in GAINS.json's timing) and compile time. Target: run under 1 s, compile under 3 s.
4. MPSO (with the r1, r2 of (2.31)), MPSO exactly as printed (2.33, no random factors),
   standard PSO and evosax's PSO on the same objective: best cost after each iteration,
   median and spread over 10 seeds. All four search the same box: smcjax's optimisers in
   their own (log-scaled) coordinates, evosax's in the same coordinates with positions clipped
   into the box before evaluation (evosax has no bounds handling).

Writes benchmarks/results/tune.json, tune.md and tune_convergence.png.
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
from smcjax._tuning.tune import make_optimizer, search_bounds, tune
from smcjax.plot import plot_convergence

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
PARTICLES, ITERATIONS, SEEDS = 50, 90, 10


def whole_tune(scenario, repeats=3):
    runs = []
    for seed in range(repeats):
        result = tune(scenario, particles=PARTICLES, iterations=ITERATIONS, seed=seed)
        runs.append(result.timing | {"cost": result.cost})
    return {
        "runs": runs,
        "median_run_s": float(np.median([r["run_s"] for r in runs])),
        # The later seeds reuse the first run's programs (docs/scaling.md, "Compile once").
        "first_compile_s": runs[0]["compile_s"],
    }


def smcjax_histories(scenario, algorithm, random_factors=True):
    names, bounds = search_bounds(scenario)
    optimizer = make_optimizer(algorithm, bounds, PARTICLES, 5, ITERATIONS, random_factors)
    batch_cost = jax.vmap(make_cost(scenario, names))

    def one(seed):
        return optimizer.run(jax.random.PRNGKey(seed), batch_cost, ITERATIONS)[1]

    return np.asarray(jax.jit(jax.vmap(one))(jnp.arange(SEEDS)))


def evosax_histories(scenario):
    names, bounds = search_bounds(scenario)
    batch_cost = jax.vmap(make_cost(scenario, names))
    lo, hi = bounds.search_lower, bounds.search_upper
    # Imported here: evosax.algorithms makes JAX arrays at import, which would start JAX's
    # backend before smcjax could set its XLA flags (smcjax._xla_flags).
    from evosax.algorithms import PSO as EvosaxPSO

    strategy = EvosaxPSO(population_size=PARTICLES, solution=jnp.zeros(len(names)))
    params = strategy.default_params

    def evaluate(z):
        return batch_cost(bounds.to_real_space(jnp.clip(z, lo, hi)))

    def one(seed):
        key_init, key_run = jax.random.split(jax.random.PRNGKey(seed))
        population = lo + (hi - lo) * jax.random.uniform(key_init, (PARTICLES, len(names)))
        fitness = evaluate(population)
        state = strategy.init(key_init, population, fitness, params)

        def step(state, key):
            population, state = strategy.ask(key, state, params)
            raw = evaluate(population)
            fitness = jnp.where(jnp.isfinite(raw), raw, jnp.inf)
            state, _ = strategy.tell(key, population, fitness, state, params)
            return state, state.best_fitness

        # The initial evaluation counts as the first iteration, as in smcjax's optimisers.
        _, history = jax.lax.scan(step, state, jax.random.split(key_run, ITERATIONS - 1))
        return jnp.concatenate([jnp.min(fitness)[None], history])

    return np.asarray(jax.jit(jax.vmap(one))(jnp.arange(SEEDS)))


def summary(histories):
    final = histories[:, -1]
    return {
        "final_median": float(np.median(final)),
        "final_min": float(np.min(final)),
        "final_max": float(np.max(final)),
        "median_per_iteration": np.median(histories, axis=0).tolist(),
        "min_per_iteration": histories.min(axis=0).tolist(),
        "max_per_iteration": histories.max(axis=0).tolist(),
    }


def main():
    scenario = sj.load_scenario(SCENARIO)
    system, params, x0, config = sj.build_closed_loop(scenario)
    thesis = float(
        sj.simulate(system, scenario.controller.gains, params, x0, config).metrics["ise"]
    )
    timing = whole_tune(scenario)
    curves = {}
    for label, fn in {
        "MPSO (r1, r2)": lambda: smcjax_histories(scenario, "mpso", True),
        "MPSO as printed (2.33)": lambda: smcjax_histories(scenario, "mpso", False),
        "PSO (2.31)": lambda: smcjax_histories(scenario, "pso"),
        "evosax PSO": lambda: evosax_histories(scenario),
    }.items():
        start = time.perf_counter()
        curves[label] = fn()
        print(f"{label}: {time.perf_counter() - start:.1f} s (10 seeds, compile included)")
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    plot_convergence(
        list(curves.values()),
        out / "tune_convergence.png",
        labels=list(curves),
        title=f"Van der Pol PID-SMC: best ISE, median and min-max over {SEEDS} seeds",
        ylabel="best ISE",
    )
    result = {
        "scenario": "examples/van_der_pol_tracking.toml",
        "particles": PARTICLES,
        "iterations": ITERATIONS,
        "seeds": SEEDS,
        "thesis_gains_ise": thesis,
        "machine": {
            "processor": platform.processor(),
            "python": platform.python_version(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "jax": jax.__version__,
            "cpu_devices": jax.device_count(),
        },
        "whole_tune": timing,
        "convergence": {label: summary(h) for label, h in curves.items()},
    }
    (out / "tune.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"Whole 50 x 90 MPSO tune: run {timing['median_run_s']:.3f} s (target < 1 s), compile "
        f"{timing['first_compile_s']:.2f} s (target < 3 s; the first run, the others reuse its "
        f"programs), run time the median of {len(timing['runs'])} runs.",
        "",
        f"| optimiser | final best ISE, median | min | max | (thesis gains: {thesis:.4g}) |",
        "|---|---|---|---|---|",
    ]
    for label, h in curves.items():
        s = summary(h)
        lines.append(
            f"| {label} | {s['final_median']:.4g} | {s['final_min']:.4g} | "
            f"{s['final_max']:.4g} | |"
        )
    (out / "tune.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
