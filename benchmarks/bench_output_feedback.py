"""Output feedback: do gains tuned with the sensor's noise in the loop do better on fresh noise?

The scenario (issue 23's done-when): examples/pendulum_stabilisation.toml balanced from its
angle alone, ``[sensor] measure = ["theta"]`` with white noise of 1e-3 rad per 1 ms sample,
and Levant's differentiator (order 2, L = 1e4) filling the rate the PID-SMC law needs.

For each case (an objective, a swarm, a tuning seed) MPSO tunes the five gains three ways:

- *noise-tuned*: the cost is the mean over ``noise_seeds`` realisations (realisations
  0 .. noise_seeds - 1 of ``[sensor] seed = 0``, the same for every particle);
- *noise-free*: the same loop (sensor, estimator) with noise 0 (the done-when's comparison);
- *exact-state*: the example as it is, the law reading the exact state (how its gains were
  tuned before output feedback).

Each gain set then runs on 20 fresh noise realisations that no tune saw (realisation 0 of
seeds 1000 .. 1019), the same 20 for all (a paired comparison); the table reports their ISE,
total variation of u (the ``chattering`` metric) and objective: mean, standard deviation, the
mean and standard deviation of the paired difference noise-tuned - noise-free, and on how
many of the 20 the noise-tuned gains do better.

The cases:

1. the scenario's own objective, ISE plus 1e-6 x the total variation of u, with
   ``noise_seeds = 8`` (the done-when as written): three tuning seeds at 30 particles x 30
   iterations, and one at the CLI's 50 x 90 (is the finding the small swarm's?);
2. ISE alone (``weights = {}``): under noise the scenario's chattering term is several
   times the ISE, so objective 1 mostly rewards a quiet u. With ``noise_seeds = 8`` and
   with 32 (does the tune over-fit its realisations?), three tuning seeds each.

The run's wall and CPU time, and the load it ran under, are at the end of its table.
Writes benchmarks/results/output_feedback.json and .md.
"""

import copy
import json
import os
import platform
import time
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import smcjax as sj
from smcjax._sim.sensor import noise_key, with_key
from smcjax._sim.simulate import rollout
from smcjax._tuning.cost import objective_value

HERE = Path(__file__).resolve().parent
SCENARIO = HERE.parent / "examples" / "pendulum_stabilisation.toml"
NOISE = 1e-3  # rad, per sample
ESTIMATOR = {"kind": "levant", "order": 2, "L": 1e4}
FRESH = tuple(1000 + i for i in range(20))  # realisation 0 of each: no tune saw them
SWARM = dict(algorithm="mpso", particles=30, subswarms=5, iterations=30)
LARGE = dict(algorithm="mpso", particles=50, subswarms=5, iterations=90)
# The tuning objective's weights: None keeps the scenario's (ISE + 1e-6 x TV(u)).
OBJECTIVES = {"scenario": None, "ise": {}}
OBJECTIVE_NAMES = {"scenario": "ISE + 1e-6 TV(u) (the scenario's)", "ise": "ISE alone"}
# (objective, noise_seeds, swarm, tuning seeds)
CASES = (
    ("scenario", 8, SWARM, (0, 1, 2)),
    ("scenario", 8, LARGE, (0,)),
    ("ise", 8, SWARM, (0, 1, 2)),
    ("ise", 32, SWARM, (0, 1, 2)),
)
GAIN_SETS = ("noise_tuned", "noise_free", "exact_state")


def scenario(noise: float | None, weights: dict | None, noise_seeds: int = 1):
    """The example with the sensor and the estimator (``noise=None``: the example as it is,
    exact state), under the objective ``weights`` (None: the scenario's)."""
    data = copy.deepcopy(tomllib.loads(SCENARIO.read_text()))
    if noise is not None:
        data["sensor"] = {
            "measure": ["theta"],
            "noise": {"theta": noise},
            "seed": 0,
            "noise_seeds": noise_seeds,
        }
        data["estimator"] = dict(ESTIMATOR)
    if weights is not None:
        data["tuning"]["weights"] = weights
    return sj.scenario_from_dict(data)


def fresh_evaluator(weights: dict | None):
    """``evaluate(gains) -> {"ise", "chattering", "objective", "late_theta"}``, each of shape
    (20,): one rollout per fresh realisation, the objective as the tuning cost computes it,
    ``late_theta`` the largest |theta| after 2 s (issue 23's upright check)."""
    fresh = scenario(NOISE, weights)
    system, params, x0, config = sj.build_closed_loop(fresh)
    keys = jnp.stack([noise_key(seed, 0) for seed in FRESH])
    tuning = fresh.tuning
    tuned_weights = {k: jnp.asarray(v, dtype=float) for k, v in tuning.weights.items()}
    x0 = jnp.asarray(x0, dtype=float)

    @jax.jit
    def evaluate(gains):
        def one(key):
            sol = rollout(with_key(system, key), gains, params, x0, config)
            m = sol.metrics
            cost = objective_value(m, tuning.objective, tuned_weights, config.t1)
            late = jnp.max(jnp.where(sol.ts >= 2.0, jnp.abs(sol.states[:, 0]), 0.0))
            return m["ise"], m["chattering"], cost, late

        return jax.vmap(one)(keys)

    def run(gains):
        gains = {k: jnp.asarray(v, dtype=float) for k, v in gains.items()}
        values = map(np.asarray, evaluate(gains))
        names = ("ise", "chattering", "objective", "late_theta")
        return dict(zip(names, values, strict=True))

    return run


def summary(values) -> dict:
    return {
        "mean": float(np.mean(values)),
        "std": float(np.std(values, ddof=1)),
        "max": float(np.max(values)),
    }


def tuned(cache: dict, key: tuple, make_scenario, swarm: dict, seed: int) -> dict:
    """One tune, cached: the noise-free and exact-state tunes of a case do not depend on its
    noise_seeds."""
    if key not in cache:
        start = time.perf_counter()
        result = sj.tune(make_scenario(), seed=seed, **swarm)
        cache[key] = {
            "gains": result.gains,
            "tune_cost": result.cost,
            "wall_s": time.perf_counter() - start,
            "compile_s": result.timing["compile_s"],
            "run_s": result.timing["run_s"],
        }
    return cache[key]


def case_row(objective, noise_seeds, swarm, seed, evaluate, cache) -> dict:
    weights = OBJECTIVES[objective]
    size = (swarm["particles"], swarm["iterations"])
    row = {"objective": objective, "noise_seeds": noise_seeds, "tune_seed": seed, **swarm}
    makers = {
        "noise_tuned": (noise_seeds, lambda: scenario(NOISE, weights, noise_seeds)),
        "noise_free": ("noise-free", lambda: scenario(0.0, weights)),
        "exact_state": ("exact", lambda: scenario(None, weights)),
    }
    fresh = {}
    for which, (tag, make) in makers.items():
        row[which] = tuned(cache, (objective, tag, size, seed), make, swarm, seed)
        fresh[which] = evaluate(row[which]["gains"])
    row["fresh"] = {}
    for metric in ("ise", "chattering", "objective", "late_theta"):
        diff = fresh["noise_tuned"][metric] - fresh["noise_free"][metric]
        row["fresh"][metric] = {
            **{which: summary(fresh[which][metric]) for which in GAIN_SETS},
            "paired_difference": summary(diff),
            "noise_tuned_better": int(np.sum(diff < 0)),
        }
    ise = row["fresh"]["ise"]
    print(
        f"{objective} noise_seeds {noise_seeds} seed {seed} {size[0]}x{size[1]}: ISE "
        f"{ise['noise_tuned']['mean']:.4e} (noise-tuned) vs {ise['noise_free']['mean']:.4e} "
        f"(noise-free), {ise['exact_state']['mean']:.4e} (exact-state)",
        flush=True,
    )
    return row


def references(evaluate) -> dict:
    """The scenario's own (the thesis's) gains: exact state without noise, and on the fresh
    realisations through the sensor and the estimator."""
    base = sj.load_scenario(SCENARIO)
    system, params, x0, config = sj.build_closed_loop(base)
    exact = sj.simulate(system, dict(base.controller.gains), params, x0, config)
    fresh = evaluate(dict(base.controller.gains))
    return {
        "exact_state": {
            "ise": float(exact.metrics["ise"]),
            "chattering": float(exact.metrics["chattering"]),
        },
        "levant_fresh": {k: summary(fresh[k]) for k in ("ise", "chattering", "late_theta")},
    }


def _cell(stats: dict, fmt: str = ".4e") -> str:
    return f"{stats['mean']:{fmt}} +- {stats['std']:.1e}"


def _case(row) -> str:
    return (
        f"| {OBJECTIVE_NAMES[row['objective']]} | {row['noise_seeds']} | "
        f"{row['particles']} x {row['iterations']} | {row['tune_seed']} |"
    )


def markdown(result: dict) -> str:
    ref = result["references"]
    n = len(FRESH)
    lines = [
        f"Device: {result['device']}; {result['cores']} cores, 1-minute load average "
        f"{result['load_average_1min']:.1f} at the start (the machine was shared). "
        "examples/pendulum_stabilisation.toml balanced from theta alone (noise "
        f"{NOISE:g} rad per 1 ms sample, Levant order 2, L = {ESTIMATOR['L']:g}). MPSO with "
        "r1, r2, 5 subswarms. *Noise-tuned*: the mean cost over `noise_seeds` realisations "
        "of seed 0; *noise-free*: the same loop with noise 0; *exact-state*: the example "
        f"without sensor or estimator. All evaluated on the same {n} fresh realisations "
        f"(realisation 0 of seeds {FRESH[0]} .. {FRESH[-1]}, through the sensor and Levant): "
        "mean +- standard deviation over them; *paired* is the mean +- standard deviation of "
        "(noise-tuned - noise-free) on each realisation, *better* on how many of them the "
        "noise-tuned gains' value is the lower.",
        "",
        f"The scenario's gains for scale: ISE {ref['exact_state']['ise']:.4e} with the exact "
        f"state, {_cell(ref['levant_fresh']['ise'])} through the sensor and Levant on the "
        f"fresh realisations (total variation of u {ref['exact_state']['chattering']:.0f} N "
        f"and {ref['levant_fresh']['chattering']['mean']:.0f} N).",
        "",
        "ISE on the fresh realisations:",
        "",
        "| objective | noise_seeds | swarm | tune seed | noise-tuned | noise-free-tuned | "
        "exact-state-tuned | paired | better |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        f = row["fresh"]["ise"]
        lines.append(
            f"{_case(row)} {_cell(f['noise_tuned'])} | {_cell(f['noise_free'])} | "
            f"{_cell(f['exact_state'])} | {f['paired_difference']['mean']:+.2e} +- "
            f"{f['paired_difference']['std']:.1e} | {f['noise_tuned_better']}/{n} |"
        )
    lines += [
        "",
        "The tuning objective, the total variation of u (mean) and the largest |theta| after "
        "2 s (the worst of the realisations) on the fresh realisations:",
        "",
        "| objective | noise_seeds | swarm | tune seed | objective: noise-tuned | noise-free-"
        "tuned | exact-state-tuned | better | TV(u) [N]: noise-tuned | noise-free-tuned | "
        "exact-state-tuned | max \\|theta\\| after 2 s [rad]: noise-tuned | noise-free-tuned "
        "| exact-state-tuned |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        f, tv, late = (row["fresh"][k] for k in ("objective", "chattering", "late_theta"))
        lines.append(
            f"{_case(row)} {_cell(f['noise_tuned'])} | {_cell(f['noise_free'])} | "
            f"{_cell(f['exact_state'])} | {f['noise_tuned_better']}/{n} | "
            + " | ".join(f"{tv[w]['mean']:.0f}" for w in GAIN_SETS)
            + " | "
            + " | ".join(f"{late[w]['max']:.1e}" for w in GAIN_SETS)
            + " |"
        )
    lines += [
        "",
        "Tuned gains (Kp, Ki, Kd, k, ksc), the tune's own cost and its wall time (compile "
        "included; a tune of a structure already compiled in the process compiles nothing):",
        "",
        "| objective | noise_seeds | swarm | tune seed | noise-tuned | noise-free-tuned | "
        "exact-state-tuned |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        cells = []
        for which in GAIN_SETS:
            gains = ", ".join(f"{row[which]['gains'][k]:.4g}" for k in ("Kp", "Ki", "Kd", "k"))
            cells.append(
                f"{gains}, {row[which]['gains']['ksc']:.4g}; cost "
                f"{row[which]['tune_cost']:.4e}; {row[which]['wall_s']:.0f} s"
            )
        lines.append(f"{_case(row)} " + " | ".join(cells) + " |")
    verdicts = []
    for verdict in result["done_when"]:
        seeds = f"`noise_seeds = {verdict['noise_seeds']}`"
        if verdict["objective"] == "scenario" and verdict["noise_seeds"] == 8:
            met = "met" if verdict["met"] else "NOT met"
            verdicts.insert(0, f"**{met}** ({verdict['wins']})")
        else:
            where = OBJECTIVE_NAMES[verdict["objective"]]
            verdicts.append(f"{where}, {seeds}: the noise-tuned mean ISE {verdict['wins']}")
    lines += [
        "",
        "Done-when (issue 23: gains tuned with noise in the loop, `noise_seeds = 8`, have the "
        "lower mean ISE over the 20 fresh realisations than gains tuned noise-free, on the "
        "scenario as it is): "
        + verdicts[0]
        + ". The investigation: "
        + "; ".join(verdicts[1:])
        + ".",
    ]
    return "\n".join(lines)


def main():
    load = os.getloadavg()[0]
    start, cpu = time.perf_counter(), time.process_time()
    evaluators = {objective: fresh_evaluator(w) for objective, w in OBJECTIVES.items()}
    refs = references(evaluators["scenario"])
    rows, cache = [], {}
    for objective, noise_seeds, swarm, seeds in CASES:
        for seed in seeds:
            row = case_row(objective, noise_seeds, swarm, seed, evaluators[objective], cache)
            rows.append(row)
    done = {}
    for objective, noise_seeds, _, _ in CASES:
        mine = [r for r in rows if (r["objective"], r["noise_seeds"]) == (objective, noise_seeds)]
        wins = [
            r["fresh"]["ise"]["noise_tuned"]["mean"] < r["fresh"]["ise"]["noise_free"]["mean"]
            for r in mine
        ]
        done[objective, noise_seeds] = {
            "met": all(wins),
            "wins": f"lower in {sum(wins)} of {len(wins)} tunes",
        }
    result = {
        "device": jax.devices()[0].device_kind,
        "platform": platform.platform(),
        "processor": platform.processor(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "cores": os.cpu_count(),
        "load_average_1min": load,
        "load_average_1min_end": os.getloadavg()[0],
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "noise_rad": NOISE,
        "estimator": ESTIMATOR,
        "fresh_seeds": list(FRESH),
        "references": refs,
        "rows": rows,
        "done_when": [
            {"objective": objective, "noise_seeds": noise_seeds, **verdict}
            for (objective, noise_seeds), verdict in done.items()
        ],
        "wall_s": time.perf_counter() - start,
        "cpu_s": time.process_time() - cpu,
    }
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "output_feedback.json").write_text(json.dumps(result, indent=2) + "\n")
    text = (
        markdown(result)
        + f"\n\nWhole run: {result['wall_s']:.0f} s wall, {result['cpu_s']:.0f} s of this "
        + f"process's CPU time (1-minute load average {result['load_average_1min_end']:.1f} at "
        + "the end).\n"
    )
    (out / "output_feedback.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
