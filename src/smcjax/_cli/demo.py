"""``smcjax demo``: the main job on the built-in default scenario.

MPSO-tunes the thesis's PID-SMC on Van der Pol tracking (section 3.4, Example 2), then
simulates the tuned gains against the thesis's gains and writes the gains, a metrics table and
plots to one folder.
"""

import argparse
from importlib import resources
from pathlib import Path

from ._output import MAX_SEED, bounded_int
from .tune import MAX_ITERATIONS, MAX_PARTICLES

COMPARED = (
    "ise",
    "iae",
    "itae",
    "settling_time",
    "overshoot",
    "chattering",
    "effort",
    "max_abs_u",
    "reaching_time",
)


#: The files the demo writes to its folder.
OUTPUTS = (
    "gains.json",
    "metrics.md",
    "metrics.json",
    "response.png",
    "convergence.png",
    "trace_thesis.csv",
    "trace_mpso.csv",
    "tune.ckpt.npz",
)


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="tune the built-in default scenario and compare with the thesis's gains",
        description="MPSO-tune PID-SMC on the thesis's Van der Pol scenario, then compare the "
        "tuned gains with the thesis's gains (gains.json, metrics.md/json, plots).",
    )
    p.add_argument("--out", default="out", help="output folder (default out/)")
    p.add_argument("--scenario", help="another scenario instead of the built-in default")
    p.add_argument("--particles", type=bounded_int(1, MAX_PARTICLES), default=50)
    p.add_argument(
        "--subswarms",
        type=bounded_int(1, MAX_PARTICLES),
        default=5,
        help="subpopulations (default 5; they must divide --particles)",
    )
    p.add_argument("--iterations", type=bounded_int(1, MAX_ITERATIONS), default=90)
    p.add_argument("--seed", type=bounded_int(0, MAX_SEED), default=0)
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def default_scenario_path() -> Path:
    # The thesis's Van der Pol example, shipped with the package (src/smcjax/examples).
    return Path(str(resources.files("smcjax") / "examples" / "van_der_pol_tracking.toml"))


def run(args: argparse.Namespace) -> int:
    from .._sim.build import build_closed_loop
    from .._sim.simulate import simulate
    from .._spec.files import write_text
    from .._spec.schema import load_scenario
    from .._tuning.cost import objective_value
    from .._tuning.tune import gains_at_bounds, tune
    from ..plot import plot_convergence, plot_response
    from ._output import check_output_folder, check_paths, dump_json, metrics_dict, write_trace_csv
    from .tune import objective_label, progress_printer, warn_at_bounds

    out = check_output_folder(args.out, "--out")
    check_paths(
        inputs={"--scenario": args.scenario},
        outputs={f"--out {name}": out / name for name in OUTPUTS},
    )
    path = Path(args.scenario) if args.scenario else default_scenario_path()
    scenario = load_scenario(path)
    out.mkdir(parents=True, exist_ok=True)
    print(f"scenario: {path.name} ({scenario.plant.name}, {scenario.controller.name})")
    result = tune(
        scenario,
        particles=args.particles,
        subswarms=args.subswarms,
        iterations=args.iterations,
        seed=args.seed,
        checkpoint=out / "tune.ckpt.npz",
        progress=progress_printer(args.quiet, args.iterations),
    )
    dump_json(result.to_json(), out / "gains.json")
    warn_at_bounds(gains_at_bounds(scenario, result.gains), "tuned")
    objective = objective_label(scenario)

    runs = {"thesis": scenario.controller.gains, "mpso": result.gains}
    solutions, table = {}, {}
    for label, gains in runs.items():
        system, params, x0, config = build_closed_loop(scenario)
        sol = simulate(system, gains, params, x0, config)
        solutions[label] = sol
        metrics = metrics_dict(sol.metrics)
        metrics["cost"] = float(
            objective_value(
                sol.metrics, scenario.tuning.objective, scenario.tuning.weights, config.t1
            )
        )
        table[label] = {"gains": dict(gains), "metrics": metrics}
        write_trace_csv(out / f"trace_{label}.csv", system, sol)
    dump_json(table, out / "metrics.json")

    lines = [
        f"# {scenario.plant.name} / {scenario.controller.name}: thesis gains vs MPSO-tuned",
        "",
        f"Scenario `{path.name}`, solver {scenario.simulation.solver}, dt = "
        f"{scenario.simulation.dt} s, t1 = {scenario.simulation.t1} s; MPSO "
        f"{result.particles} particles x {result.iterations} iterations, seed {result.seed}.",
        "",
        "| | " + " | ".join(runs) + " |",
        "|---|" + "---|" * len(runs),
    ]
    for name in scenario.controller.gains:
        lines.append(f"| {name} | " + " | ".join(f"{runs[r][name]:.6g}" for r in runs) + " |")
    for name in ("cost", *COMPARED):
        cells = []
        for r in runs:
            v = table[r]["metrics"][name]
            cells.append("n/a" if v != v else f"{v:.6g}")
        label = f"cost ({objective})" if name == "cost" else name
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    t = result.timing
    lines += [
        "",
        f"Tuning: compile {t['compile_s']:.2f} s, run {t['run_s']:.2f} s for {t['rollouts']} "
        f"rollouts of {t['steps_per_rollout']} steps.",
    ]
    write_text(out / "metrics.md", "\n".join(lines) + "\n")
    state_names = build_closed_loop(scenario)[0].plant.state_names
    plot_response(
        [solutions["thesis"], solutions["mpso"]],
        state_names,
        out / "response.png",
        labels=["thesis gains", "MPSO-tuned gains"],
        title=f"{scenario.plant.name}: PID-SMC, thesis vs MPSO-tuned gains",
    )
    plot_convergence(
        [result.history],
        out / "convergence.png",
        labels=["MPSO"],
        title="MPSO convergence",
        ylabel=f"best cost ({objective})",
    )
    print("\n".join(lines))
    print(
        f"\nwrote {out}/: gains.json, metrics.md, metrics.json, response.png, convergence.png,"
        " trace_*.csv"
    )
    return 0
