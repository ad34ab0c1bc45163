"""``smcjax tune``: MPSO / PSO tuning of a scenario's gains."""

import argparse
import sys
from pathlib import Path

from ._output import MAX_SEED, bounded_int

# Upper limits of the swarm arguments: far above any useful run (the thesis uses 50 x 90),
# low enough that the swarm's arrays and the history stay small and a typo such as
# --iterations 1000000000 is refused at once instead of running for days.
MAX_PARTICLES = 1_000_000
MAX_ITERATIONS = 1_000_000


def register(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="tune the scenario's [tuning] gains with MPSO or PSO",
        description="Tune the gains named in the scenario's [tuning] bounds; the whole swarm's "
        "rollouts run in one vmapped call per iteration.",
    )
    p.add_argument("scenario", help="scenario TOML file with a [tuning] table")
    p.add_argument("--algorithm", default="mpso", help="mpso (2.33)-(2.35) or pso (2.31)")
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
    p.add_argument("--out", required=True, help="GAINS.json to write")
    p.add_argument("--plot", help="PNG of the convergence curve")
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
        "--robust", action="store_true", help="tune the [robust] aggregate of the scenario"
    )
    p.add_argument(
        "--devices",
        default="auto",
        help="shard the swarm over N JAX devices; auto (default): as many as pay off for the "
        "batch (one per CPU core for a large swarm; one for a --robust grid, whose sharded "
        "costs differ in the last bits), 1: one device",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._spec.errors import ConfigError
    from .._spec.files import check_input, is_stdout
    from .._spec.schema import load_scenario
    from .._tuning.tune import ProgressLine, compile_counts, tune
    from ._output import (
        FIGURE_FORMATS,
        check_output_file,
        check_paths,
        dump_json,
        report_stream,
    )

    check_output_file(args.out, "--out")
    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_output_file(args.checkpoint, "--checkpoint")
    if is_stdout(args.checkpoint):
        raise ConfigError("--checkpoint must be a file that --resume can read back, not -")
    check_paths(
        inputs={"scenario": args.scenario},
        outputs={"--out": args.out, "--plot": args.plot, "--checkpoint": args.checkpoint},
    )
    if args.resume and not args.checkpoint:
        raise ConfigError("--resume needs --checkpoint FILE")
    if args.resume:
        check_input(args.checkpoint, "checkpoint")
    scenario = load_scenario(args.scenario)
    cost_fn = None
    if args.robust:
        from .._tuning.robust import format_robust_report, robust_cost, robust_report

        cost_fn = robust_cost(scenario)  # its grid runs whole on each of tune's devices
    progress = None if args.quiet else ProgressLine(args.iterations)
    try:
        result = tune(
            scenario,
            algorithm=args.algorithm,
            particles=args.particles,
            subswarms=args.subswarms,
            iterations=args.iterations,
            seed=args.seed,
            random_factors=not args.no_random_factors,
            checkpoint=args.checkpoint,
            resume=args.resume,
            checkpoint_every=args.checkpoint_every,
            progress=progress,
            cost_fn=cost_fn,
            devices=args.devices,
        )
    except KeyboardInterrupt:
        if args.checkpoint:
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
    # The result first: an output that cannot be written leaves the gains on screen.
    report = report_stream(args.out, args.plot)
    print(
        f"tuned {', '.join(result.names)} with {result.algorithm} ({result.particles} x "
        f"{result.iterations}, seed {result.seed})",
        file=report,
    )
    for name, value in result.gains.items():
        print(f"  {name:<6} {value:.8g}", file=report)
    what = f"[robust] {scenario.robust['aggregate']} " if args.robust else ""
    print(f"  cost ({what}{scenario.tuning.objective}) {result.cost:.8g}", file=report)
    if args.robust:
        print(format_robust_report(document["robust"]), file=report)
    t = result.timing
    print(
        f"  compile {t['compile_s']:.2f} s ({compile_counts(t)}), run {t['run_s']:.2f} s on "
        f"{t['devices']} device{'s' if t['devices'] > 1 else ''}, "
        f"{t['rollouts'] / max(t['run_s'], 1e-12):,.0f} rollouts/s",
        file=report,
    )
    report.flush()
    dump_json(document, args.out)
    if args.plot:
        from ..plot import plot_convergence

        plot_convergence(
            [result.history],
            args.plot,
            labels=[result.algorithm.upper()],
            title=f"{result.algorithm.upper()} on {Path(args.scenario).stem}",
            ylabel=f"best {scenario.tuning.objective.upper()}",
        )
    print(f"wrote {args.out}", file=report)
    return 0
