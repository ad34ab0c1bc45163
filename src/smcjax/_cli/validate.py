"""``smcjax validate``: Monte Carlo validation of a GAINS.json file's gains over fresh draws
of the ``[robust]`` distribution (docs/refine-robust.md, "Monte Carlo validation")."""

import argparse

from ._output import MAX_SEED, bounded_int

MAX_SAMPLES = 10**7


def add_gains_source(p) -> None:
    """The positional GAINS.json and ``--scenario``, as validate and sensitivity take them."""
    p.add_argument("gains", help="GAINS.json from `smcjax tune`, `refine` or `pareto pick`")
    p.add_argument(
        "--scenario",
        help="scenario TOML to evaluate the gains on (default: the one inside GAINS.json), "
        "e.g. the tuned scenario with a [robust] distribution added",
    )


def load_gains_scenario(args):
    """``(scenario with the document's gains, infeasible note or None)``."""
    from .._spec.schema import (
        document_gains,
        infeasible_note,
        load_scenario,
        read_gains_document,
        scenario_from_gains_document,
    )
    from .._spec.text import cut

    document = read_gains_document(args.gains)
    if args.scenario is None:
        scenario, _ = scenario_from_gains_document(document, str(args.gains))
    else:
        scenario = load_scenario(args.scenario)
        gains = document_gains(document, scenario.controller.info, cut(str(args.gains)))
        scenario = scenario.replace(gains=gains)
    return scenario, infeasible_note(document)


def register(sub) -> None:
    p = sub.add_parser(
        "validate",
        help="Monte Carlo validation of gains over the [robust] distribution",
        description="Evaluate the cost and every metric of the gains of GAINS.json on fresh "
        "draws of the scenario's [robust] distribution (uniform in its box without one), held "
        "out from any tuning seed; report their percentiles and the fraction of draws that "
        "meet each [tuning] constraint.",
    )
    add_gains_source(p)
    p.add_argument(
        "--samples",
        type=bounded_int(1, MAX_SAMPLES),
        default=1000,
        help="parameter draws (default 1000)",
    )
    p.add_argument(
        "--seed", type=bounded_int(0, MAX_SEED), default=0, help="the draws' seed (default 0)"
    )
    p.add_argument(
        "--batch",
        type=bounded_int(1, MAX_SAMPLES),
        default=256,
        help="draws per vmapped call (default 256; memory only, the result is the same)",
    )
    p.add_argument("--plot", help="histograms of the cost and the constrained metrics")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ._output import FIGURE_FORMATS, check_output_file, check_paths, print_json, warn

    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_paths(
        inputs={"gains file": args.gains, "--scenario": args.scenario},
        outputs={"--plot": args.plot},
    )
    scenario, note = load_gains_scenario(args)

    from .._tuning.validate import describe_marginals, format_validation, validate

    drawn = describe_marginals(scenario)
    if drawn is not None:
        warn(drawn)
    progress = None
    if not args.quiet:
        from ._progress import ProgressLine

        line = ProgressLine()
        progress = lambda done, total: line.update(done, total, "validate samples")  # noqa: E731
    result = validate(
        scenario,
        samples=args.samples,
        seed=args.seed,
        batch=args.batch,
        source=str(args.gains),
        progress=progress,
    )
    summary = result.summary()
    if note is not None:
        warn(note)
    if summary["diverged"]:
        warn(f"{summary['diverged']:,} of {summary['samples']:,} samples diverged")
    if args.json:
        print_json(summary)
    else:
        print(format_validation(summary))
    if args.plot:
        from ..plot import plot_validation

        plot_validation(result, args.plot)
    return 0
