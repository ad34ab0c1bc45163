"""``smcjax tune``: MPSO / PSO tuning of a scenario's gains."""

import argparse
import sys
from pathlib import Path

from . import _distributed
from ._output import MAX_SEED, bounded_int

# Upper limits of the swarm arguments: far above any useful run (the thesis uses 50 x 90),
# low enough that the swarm's arrays and the history stay small and a typo such as
# --iterations 1000000000 is refused at once instead of running for days.
MAX_PARTICLES = 1_000_000
MAX_ITERATIONS = 1_000_000
# The Pareto archive is compared with itself pairwise every iteration (quadratic in its size).
MAX_ARCHIVE = 10_000
# The exit status of a tune or refine whose gains violate their [tuning] constraints (the
# least-violating gains are still written, marked infeasible; docs/cli.md "Exit status").
INFEASIBLE_STATUS = 5


def register(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="tune the scenario's [tuning] gains with MPSO or PSO",
        description="Tune the gains named in the scenario's [tuning] bounds; the whole swarm's "
        "rollouts run in one vmapped call per iteration.",
    )
    p.add_argument("scenario", help="scenario TOML file with a [tuning] table")
    p.add_argument(
        "--algorithm",
        help="mpso (2.33)-(2.35, the default) or pso (2.31); mopso (the only one) for a "
        "Pareto front",
    )
    p.add_argument(
        "--pareto",
        metavar="OBJECTIVES",
        help="tune for the Pareto front of 2 or 3 metrics, e.g. ise,chattering (or [tuning] "
        "objectives): --out is then PARETO.json and --plot the front",
    )
    p.add_argument(
        "--archive",
        type=bounded_int(1, MAX_ARCHIVE),
        help="Pareto tune: the most points the front keeps (default 100)",
    )
    p.add_argument(
        "--particles",
        type=bounded_int(1, MAX_PARTICLES),
        default=50,
        help="swarm size (default 50)",
    )
    p.add_argument(
        "--subswarms",
        type=bounded_int(1, MAX_PARTICLES),
        default=5,
        help="subpopulations (default 5)",
    )
    p.add_argument(
        "--iterations",
        type=bounded_int(1, MAX_ITERATIONS),
        default=90,
        help="iterations (default 90)",
    )
    p.add_argument(
        "--seed", type=bounded_int(0, MAX_SEED), default=0, help="PRNG seed (default 0)"
    )
    p.add_argument(
        "--no-random-factors",
        action="store_true",
        help="MPSO exactly as printed in (2.33), without r1, r2",
    )
    p.add_argument("--out", required=True, help="GAINS.json (PARETO.json with --pareto) to write")
    p.add_argument("--plot", help="PNG of the convergence curve (of the front with --pareto)")
    p.add_argument("--checkpoint", help="checkpoint file, written every --checkpoint-every")
    p.add_argument(
        "--checkpoint-every",
        type=bounded_int(1, MAX_ITERATIONS),
        default=10,
        help="iterations (default 10)",
    )
    p.add_argument("--resume", action="store_true", help="continue from --checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the result as one JSON object (stdout); progress and warnings on stderr",
    )
    p.add_argument(
        "--robust", action="store_true", help="tune the [robust] aggregate of the scenario"
    )
    p.add_argument(
        "--devices",
        default="auto",
        help="shard the swarm over N JAX devices; auto (default): as many as pay off for the "
        "batch (one per CPU core from 128 rollouts a core: 256 particles, or a --robust "
        "grid of as many; the one-device result bit for bit), 1: one device; with "
        "--distributed, auto is every process's devices",
    )
    _distributed.add_options(p)
    p.set_defaults(func=run)


def objective_label(scenario, robust: bool = False) -> str:
    """What a printed cost is: ``ise + 0.1 x chattering`` (the objective with its weighted
    terms, not only its first term's name), ``[robust] worst of ise``."""
    from .._tuning.tune import objective_text

    what = objective_text(scenario.tuning.objective, scenario.tuning.weights)
    if robust:
        what = f"[robust] {scenario.robust['aggregate']} of {what}"
    return what


def cost_is_ise(scenario, robust: bool = False) -> bool:
    """Whether the cost is the plain ISE of the nominal scenario (nothing to print beside)."""
    tuning = scenario.tuning
    return tuning.objective == "ise" and not tuning.weights and not robust


def nominal_ise(scenario, gains: dict) -> float:
    """The nominal scenario's ISE of ``gains`` (one rollout, what ``simulate`` reports)."""
    from .._sim.build import build_closed_loop
    from .._tuning.programs import nominal_ise as ise_of

    # simulate's program, kept across processes (a second `smcjax tune` does not trace it).
    system, params, x0, config = build_closed_loop(scenario)
    return ise_of(system, gains, params, x0, config)


def ise_beside(ise: str, robust: bool) -> str:
    """``  (ise 673.4)``, printed after a cost that is not the ISE."""
    return f"  ({'nominal ' if robust else ''}ise {ise})"


def warn_at_bounds(at_bounds: list, verb: str) -> None:
    """One stderr line per gain on a ``[tuning]`` bound (the result is kept)."""
    from ._output import warn

    for entry in at_bounds:
        warn(
            f"{verb} gain {entry['gain']} = {entry['value']:.8g} sits on its {entry['bound']} "
            f"[tuning] bound {entry['limit']:g}; widen the bounds to see whether the box or "
            "the objective stopped it"
        )


def best_text(best: float) -> str:
    """A swarm's best fitness as text: the cost, or the violation of an infeasible best (a
    constrained swarm's rank key, smcjax._tuning.constraints)."""
    from .._tuning.constraints import is_infeasible_key, key_violation

    if is_infeasible_key(best):
        return f"infeasible (violation {key_violation(best):.4g})"
    return f"{best:.6g}"


def print_constraints(report: dict, stream) -> None:
    """The constraint lines of a summary: how many hold, then value, bound and margin each."""
    from .._spec.schema import format_constraint_report

    holding = sum(entry["holds"] for entry in report["constraints"].values())
    print(f"  constraints: {holding} of {len(report['constraints'])} hold", file=stream)
    for line in format_constraint_report(report):
        print(f"    {line}", file=stream)


def say_infeasible(report: dict | None, what: str) -> None:
    """The one stderr line of a result that violates its constraints (nothing otherwise)."""
    from .._spec.schema import infeasible_line

    if report is not None and not report["feasible"]:
        print(f"smcjax: {infeasible_line(report, what)}", file=sys.stderr)


def progress_printer(quiet: bool, iterations: int):
    """``tune``'s ``progress`` callback drawing a :class:`ProgressLine` (None if quiet)."""
    if quiet:
        return None
    from ._progress import ProgressLine

    line = ProgressLine()

    def progress(iteration, best, rate):
        line.update(
            iteration, iterations, "iter", f"best {best_text(best)}  {rate:,.0f} rollouts/s"
        )

    return progress


def pareto_objectives(args, scenario) -> tuple:
    """The objectives of a Pareto tune: ``--pareto`` (before ``[tuning] objectives``), or ()."""
    from .._spec.schema import parse_objective_list

    if args.pareto is not None:
        return parse_objective_list(args.pareto)
    return scenario.tuning.objectives


def check_pareto_options(args) -> None:
    """Refuse the options a Pareto tune does not take, one line each."""
    from .._spec.errors import ConfigError

    if args.algorithm not in (None, "mopso"):
        raise ConfigError(
            f"a Pareto tune runs mopso, not {args.algorithm!r}; valid --algorithm: mopso"
        )
    refused = [
        option
        for option, given in (
            ("--checkpoint", args.checkpoint),
            ("--resume", args.resume),
            ("--no-random-factors", args.no_random_factors),
            ("--distributed", bool(getattr(args, "distributed", False))),
        )
        if given
    ]
    if refused:
        raise ConfigError(
            f"a Pareto tune (--pareto or [tuning] objectives) does not take {refused[0]}; "
            "leave it out"
        )


def run_pareto(args, scenario, objectives, out, plot) -> int:
    """``smcjax tune --pareto``: the front, its summary, PARETO.json and the front's plot."""
    from .._tuning.pareto import tune_pareto
    from .._tuning.tune import compile_counts
    from ._output import dump_json, print_json, report_stream

    line = None
    if not args.quiet:
        from ._progress import ProgressLine

        line = ProgressLine()

    def progress(iteration, size, rate):
        if line is not None:
            line.update(
                iteration, args.iterations, "iter", f"front {size} points  {rate:,.0f} rollouts/s"
            )

    result = tune_pareto(
        scenario,
        objectives,
        particles=args.particles,
        iterations=args.iterations,
        seed=args.seed,
        archive_size=args.archive or 100,
        checkpoint_every=args.checkpoint_every,
        progress=progress,
        devices=args.devices,
        robust=args.robust,
    )
    document = result.to_json()
    t = result.timing
    rate = t["rollouts"] / max(t["run_s"], 1e-12)
    own = result.scenario_point
    better = [
        i
        for i, point in enumerate(result.points)
        if all(point["objectives"][k] < own[k] for k in objectives)
    ]
    report = report_stream(out, plot)
    if args.json:
        print_json(
            {
                "out": str(out),
                "tuned": list(result.names),
                "objectives": list(objectives),
                "points": len(result.points),
                "better_than_scenario": better,
                "scenario_point": own,
                **({"feasible": result.feasible} if result.constrained else {}),
                **({"robust": result.robust} if result.robust else {}),
                "algorithm": "mopso",
                "particles": result.particles,
                "iterations": result.iterations,
                "seed": result.seed,
                "timing": {**t, "rollouts_per_s": rate},
            },
            file=report,
        )
    else:
        names = ", ".join(objectives)
        if result.robust:
            names = f"the [robust] {result.robust} of {names}"
        print(
            f"Pareto front of {names} over {', '.join(result.names)} with mopso "
            f"({result.particles} x {result.iterations}, seed {result.seed}): "
            f"{len(result.points)} non-dominated points",
            file=report,
        )
        width = max(len(k) for k in objectives)
        for name in objectives:
            column = [p["objectives"][name] for p in result.points]
            print(
                f"  {name:<{width}}  {min(column):.6g} .. {max(column):.6g}  (the scenario's "
                f"gains: {own[name]:.6g})",
                file=report,
            )
        print(
            f"  {len(better)} point{'s' if len(better) != 1 else ''} better than the scenario's "
            "gains in every objective",
            file=report,
        )
        print(
            f"  compile {t['compile_s']:.2f} s ({compile_counts(t)}), run {t['run_s']:.2f} s, "
            f"{rate:,.0f} rollouts/s",
            file=report,
        )
    report.flush()
    if result.constrained and not result.feasible:
        print(
            "smcjax: infeasible: no particle of the swarm met the constraints; the front of "
            "the least-violating gains is written (each point's violation recorded)",
            file=sys.stderr,
        )
    if out is not None:
        dump_json(document, out)
    if plot:
        from ..plot import plot_pareto_front

        plot_pareto_front(
            result.points,
            objectives,
            plot,
            marked=own,
            title=f"Pareto front on {Path(args.scenario).stem}",
        )
    if not args.json and out is not None:
        print(f"wrote {out}", file=report)
    return 0 if result.feasible else INFEASIBLE_STATUS


def run(args: argparse.Namespace) -> int:
    from .._spec.errors import ConfigError
    from .._spec.files import check_input, is_stdout
    from .._spec.schema import load_scenario
    from .._tuning.robust import format_robust_report, robust_cost, robust_report
    from .._tuning.tune import compile_counts, gains_at_bounds, tune
    from ._output import (
        FIGURE_FORMATS,
        check_output_file,
        check_paths,
        dump_json,
        print_json,
        report_stream,
    )

    # First, before JAX computes anything: join the other processes (--distributed).
    processes = _distributed.start(args)
    out, plot = processes.output(args.out), processes.output(args.plot)

    def check():
        check_output_file(out, "--out")
        check_output_file(plot, "--plot", formats=FIGURE_FORMATS)
        check_output_file(processes.output(args.checkpoint), "--checkpoint")
        if is_stdout(args.checkpoint):
            raise ConfigError("--checkpoint must be a file that --resume can read back, not -")
        check_paths(
            inputs={"scenario": args.scenario},
            outputs={
                "--out": out,
                "--plot": plot,
                "--checkpoint": processes.output(args.checkpoint),
            },
        )
        if args.resume and not args.checkpoint:
            raise ConfigError("--resume needs --checkpoint FILE")
        if args.resume:
            check_input(processes.input(args.checkpoint), "checkpoint")
        scenario = load_scenario(args.scenario)
        if pareto_objectives(args, scenario):
            check_pareto_options(args)
            return scenario, None
        if args.algorithm == "mopso" or args.archive is not None:
            raise ConfigError(
                f"{'--algorithm mopso' if args.algorithm == 'mopso' else '--archive'} is for a "
                "Pareto tune: add --pareto ise,chattering or [tuning] objectives"
            )
        # The robust grid runs whole on each of tune's devices.
        return scenario, robust_cost(scenario) if args.robust else None

    scenario, cost_fn = processes.checked(check)
    objectives = pareto_objectives(args, scenario)
    if objectives:
        return run_pareto(args, scenario, objectives, out, plot)
    try:
        result = tune(
            scenario,
            algorithm=args.algorithm or "mpso",
            particles=args.particles,
            subswarms=args.subswarms,
            iterations=args.iterations,
            seed=args.seed,
            random_factors=not args.no_random_factors,
            checkpoint=args.checkpoint,
            resume=args.resume,
            checkpoint_every=args.checkpoint_every,
            progress=progress_printer(args.quiet or not processes.main, args.iterations),
            cost_fn=cost_fn,
            devices=args.devices,
        )
    except KeyboardInterrupt:
        if args.checkpoint and not processes.main:
            print("\nsmcjax: interrupted", file=sys.stderr)
        elif args.checkpoint:
            print(
                f"\nsmcjax: interrupted; the last completed iterations are in {args.checkpoint}."
                f" Resume with: smcjax tune {args.scenario} --out {args.out} "
                f"--checkpoint {args.checkpoint} --resume (and the same options)",
                file=sys.stderr,
            )
        else:
            print("\nsmcjax: interrupted (no --checkpoint was given)", file=sys.stderr)
        return 130
    document = result.to_json()
    if args.robust:
        document["robust"] = robust_report(scenario, result.gains)
    objective = objective_label(scenario, args.robust)
    plain = cost_is_ise(scenario, args.robust)
    ise = result.cost if plain else nominal_ise(scenario, result.gains)
    at_bounds = gains_at_bounds(scenario, result.gains)
    if processes.main:
        warn_at_bounds(at_bounds, "tuned")
    t = result.timing
    rate = t["rollouts"] / max(t["run_s"], 1e-12)
    # The result first: an output that cannot be written leaves the gains on screen.
    report = processes.stream(report_stream(out, plot))
    checked = (
        {}
        if result.constraints is None
        else {"feasible": result.feasible, "constraints": result.constraints}
    )
    if args.json:
        print_json(
            {
                "out": str(out),
                "tuned": list(result.names),
                "gains": result.gains,
                "cost": result.cost,
                "objective": objective,
                "ise": ise,
                "at_bounds": at_bounds,
                "algorithm": result.algorithm,
                "particles": result.particles,
                "subswarms": result.subswarms,
                "iterations": result.iterations,
                "seed": result.seed,
                "timing": {**t, "rollouts_per_s": rate},
                **({"robust": document["robust"]} if args.robust else {}),
                **checked,
            },
            file=report,
        )

    else:
        print(
            f"tuned {', '.join(result.names)} with {result.algorithm} ({result.particles} x "
            f"{result.iterations}, seed {result.seed})",
            file=report,
        )
        for name, value in result.gains.items():
            print(f"  {name:<6} {value:.8g}", file=report)
        beside = "" if plain else ise_beside(f"{ise:.8g}", args.robust)
        print(f"  cost ({objective}) {result.cost:.8g}{beside}", file=report)
        if result.constraints is not None:
            print_constraints(result.constraints, report)
        if args.robust:
            print(format_robust_report(document["robust"]), file=report)
        print(
            f"  compile {t['compile_s']:.2f} s ({compile_counts(t)}), run {t['run_s']:.2f} s on "
            f"{t['devices']} device{'s' if t['devices'] > 1 else ''}, {rate:,.0f} rollouts/s",
            file=report,
        )
    report.flush()
    if processes.main:
        say_infeasible(
            result.constraints,
            "no particle of the swarm met the constraints; the least-violating gains",
        )
    if out is not None:
        dump_json(document, out)
    if plot:
        from .._tuning.constraints import is_infeasible_key
        from ..plot import plot_convergence

        # An infeasible best (a rank key of 1e150 and more) is left out of the curve.
        history = [float("nan") if is_infeasible_key(v) else v for v in result.history]
        plot_convergence(
            [history],
            plot,
            labels=[result.algorithm.upper()],
            title=f"{result.algorithm.upper()} on {Path(args.scenario).stem}",
            ylabel=f"best cost ({objective})",
        )
    if not args.json and out is not None:
        print(f"wrote {out}", file=report)
    return 0 if result.feasible else INFEASIBLE_STATUS
