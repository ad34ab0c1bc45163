"""``smcjax reproduce``: rerun the thesis's experiments and compare with its printed numbers."""

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="rerun the thesis's experiments; write a report beside its printed numbers",
        description="Run the thesis's experiments (pendulum stabilisation and swing-up, Van der "
        "Pol tracking, chapter 4's second-order laws, robustness, the conical tank, MPSO vs "
        "PSO, chattering, the Lyapunov check) and write DIR/report.md, DIR/results.json and "
        "DIR/figures/*.png, the thesis's values beside smcjax's.",
    )
    p.add_argument(
        "--out",
        default="reproduction",
        metavar="DIR",
        help="output folder (default reproduction/)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small swarms, few seeds, two robustness corners (a few minutes; for tests)",
    )
    p.add_argument(
        "--scenarios",
        metavar="DIR",
        help="folder with the reproduction scenarios (default: the examples shipped with smcjax)",
    )
    p.add_argument(
        "--quiet", "--no-progress", dest="no_progress", action="store_true", help="no progress bar"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._reproduce import reproduce
    from ._output import check_output_folder

    check_output_folder(args.out, "--out")
    results = reproduce(
        args.out, quick=args.quick, progress=not args.no_progress, scenarios=args.scenarios
    )
    print(
        f"wrote {args.out}/report.md, results.json and figures/ "
        f"({results['timing_s']['total']:.0f} s)"
    )
    return 0
