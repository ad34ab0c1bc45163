"""``smcjax sensitivity``: exact local sensitivities of a GAINS.json file's gains and the
Sobol indices of their cost over the ``[robust]`` distribution (docs/refine-robust.md,
"Sensitivity")."""

import argparse

from ._output import MAX_SEED, bounded_int
from .validate import MAX_SAMPLES, add_gains_source, load_gains_scenario

MAX_RESAMPLES = 10**6


def register(sub) -> None:
    p = sub.add_parser(
        "sensitivity",
        help="local derivatives of cost and metrics, and Sobol indices of the cost",
        description="Differentiate the cost by every plant parameter and each metric by "
        "every tuned gain through the rollout (automatic differentiation, exact), and "
        "estimate the first-order and total Sobol indices of the cost over the scenario's "
        "[robust] distribution (uniform in its box without one) with bootstrap intervals.",
    )
    add_gains_source(p)
    p.add_argument(
        "--samples",
        type=bounded_int(2, MAX_SAMPLES),
        default=256,
        help="rows N of each Sobol sample matrix: N (k + 2) rollouts for k parameters "
        "(default 256)",
    )
    p.add_argument(
        "--seed", type=bounded_int(0, MAX_SEED), default=0, help="the draws' seed (default 0)"
    )
    p.add_argument(
        "--resamples",
        type=bounded_int(1, MAX_RESAMPLES),
        default=200,
        help="bootstrap resamples of the confidence intervals (default 200)",
    )
    p.add_argument(
        "--batch",
        type=bounded_int(1, MAX_SAMPLES),
        default=256,
        help="rollouts per vmapped call (default 256; memory only)",
    )
    p.add_argument(
        "--metrics",
        help="comma-separated metrics to differentiate by the gains, 'all' or 'none' "
        "(default: the cost and the scenario's constrained metrics)",
    )
    p.add_argument("--no-sobol", action="store_true", help="the local sensitivities only")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ._output import check_paths, print_json, warn

    check_paths(inputs={"gains file": args.gains, "--scenario": args.scenario}, outputs={})
    metrics = None
    if args.metrics is not None:
        metrics = (
            ()
            if args.metrics == "none"
            else "all"
            if args.metrics == "all"
            else tuple(m.strip() for m in args.metrics.split(","))
        )
    scenario, note = load_gains_scenario(args)

    from .._tuning.sensitivity import format_sensitivity, sensitivity
    from .._tuning.validate import describe_marginals

    drawn = None if args.no_sobol else describe_marginals(scenario)
    if drawn is not None:
        warn(drawn)

    progress = None
    if not args.quiet:
        from ._progress import ProgressLine

        line = ProgressLine()
        progress = lambda done, total: line.update(done, total, "sobol rollouts")  # noqa: E731
    result = sensitivity(
        scenario,
        samples=args.samples,
        seed=args.seed,
        resamples=args.resamples,
        batch=args.batch,
        sobol=not args.no_sobol,
        metrics=metrics,
        source=str(args.gains),
        progress=progress,
    )
    summary = result.summary()
    if note is not None:
        warn(note)
    if summary["sobol"] is not None and summary["sobol"]["dropped"]:
        warn(f"{summary['sobol']['dropped']} Sobol rows diverged and were left out")
    if args.json:
        print_json(summary)
    else:
        print(format_sensitivity(summary))
    return 0
