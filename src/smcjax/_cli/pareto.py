"""``smcjax pareto pick``: one point of a Pareto front (PARETO.json of ``smcjax tune
--pareto``) as a GAINS document that every command takes. JAX-free."""

import argparse

from ._output import bounded_int

# Far above any front's size (the archive holds at most tune's --archive points).
MAX_INDEX = 10**9


def register(sub) -> None:
    p = sub.add_parser(
        "pareto",
        help="pick a point of the Pareto front of `smcjax tune --pareto` as GAINS.json",
        description="Work with PARETO.json, the front of `smcjax tune --pareto`.",
    )
    actions = p.add_subparsers(dest="action", metavar="{pick}", required=True)
    pick = actions.add_parser(
        "pick",
        help="one point of the front as a GAINS document",
        description="Turn one point of PARETO.json into a GAINS document (simulate --gains, "
        "refine, tank run ...): by its index, or as the minimiser of the weighted sum of the "
        "objectives, each normalised to [0, 1] over the front (docs/cli.md).",
    )
    pick.add_argument("front", metavar="PARETO.json", help="file from `smcjax tune --pareto`")
    which = pick.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--index",
        type=bounded_int(0, MAX_INDEX),
        help="the point's 0-based index (points are sorted by the first objective)",
    )
    which.add_argument(
        "--weights",
        metavar="W1,W2[,W3]",
        help="one weight >= 0 per objective: the point of least weighted normalised sum",
    )
    pick.add_argument("--out", required=True, help="GAINS.json to write")
    pick.add_argument("--json", action="store_true", help="print the pick as one JSON object")
    pick.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._spec.schema import (
        parse_weights,
        pick_index,
        picked_gains_document,
        read_pareto_document,
    )
    from .._spec.text import cut
    from .._version import __version__
    from ._output import check_output_file, check_paths, dump_json, print_json, report_stream

    check_output_file(args.out, "--out")
    check_paths(inputs={"Pareto front": args.front}, outputs={"--out": args.out})
    scenario, document = read_pareto_document(args.front)
    weights = None if args.weights is None else parse_weights(args.weights)
    index = pick_index(document, index=args.index, weights=weights)
    gains = picked_gains_document(
        scenario,
        document,
        index,
        cut(str(args.front)),
        smcjax_version=__version__,
        **({} if weights is None else {"weights": weights}),
    )
    point = document["points"][index]
    report = report_stream(args.out)
    if args.json:
        print_json({"out": args.out, "index": index, **point}, file=report)
    else:
        values = ", ".join(f"{k} {v:.6g}" for k, v in point["objectives"].items())
        print(f"point {index} of {len(document['points'])}: {values}", file=report)
        for name, value in gains["gains"].items():
            print(f"  {name:<6} {value:.8g}", file=report)
    report.flush()
    dump_json(gains, args.out)
    if not args.json:
        print(f"wrote {args.out}", file=report)
    return 0
