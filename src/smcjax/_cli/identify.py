"""``smcjax identify``: fit a scenario's plant parameters to a logged run."""

import argparse
import json
import math

from .._spec.errors import ConfigError

EPILOG = """\
examples:
  smcjax identify tank.toml --log run.csv --fit R,discharge --out FITTED.toml
  smcjax identify tank.toml --log step.csv --time t --input q --output level \\
      --fit discharge --bounds discharge=20:120 --log-scale --json --out FITTED.toml
  smcjax identify vdp.toml --log trace.csv --fit a,mu --fit-x0 --plot fit.png --out FITTED.toml

The log is a `smcjax tank run` log, a `smcjax simulate` trace, or any CSV with the columns
named by --time, --input and --output; the input is held between samples. FITTED.toml is
SCENARIO.toml with the fitted values in [plant] params, ready for `smcjax tune`.
"""


KINDS = {"tank run": "a tank run log", "simulate": "a simulate trace", "columns": "a CSV"}


def register(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="fit the plant's parameters to a logged run (rig -> model -> tune)",
        description="Replay the logged input open loop through the scenario's plant and fit "
        "the named [plant] params to the measured output (Levenberg-Marquardt through the "
        "rollout); print each with its standard error and write FITTED.toml.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md): the start values")
    p.add_argument("--log", required=True, metavar="LOG.csv", help="the logged run")
    p.add_argument("--fit", required=True, metavar="NAME[,NAME...]", help="[plant] params to fit")
    p.add_argument("--out", required=True, metavar="FITTED.toml", help="fitted scenario")
    p.add_argument("--time", metavar="COL", help="time column [s] of the log")
    p.add_argument("--input", metavar="COL", help="input column (held between samples)")
    p.add_argument("--output", metavar="COL", help="measured output column")
    p.add_argument(
        "--bounds",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="bounds of a fitted parameter (repeatable; default a factor 10 around the start)",
    )
    p.add_argument(
        "--log-scale",
        nargs="?",
        const=True,
        default=False,
        metavar="NAME[,NAME...]",
        help="fit these parameters (alone: all of them) in log coordinates",
    )
    p.add_argument(
        "--fit-x0",
        action="store_true",
        help="also fit the initial states the output does not measure (else the scenario's x0)",
    )
    p.add_argument(
        "--max-steps", type=int, default=200, help="Levenberg-Marquardt steps (default 200)"
    )
    p.add_argument("--plot", metavar="FIG.png", help="fitted vs measured output")
    p.add_argument(
        "--json",
        action="store_true",
        help='print {"params", "stderr", "correlation", "rmse", "iterations"} as the last line',
    )
    p.set_defaults(func=run)


def parse_bounds(specs) -> dict:
    """``["R=10:30", ...]`` -> ``{"R": (10.0, 30.0)}``; one-line errors otherwise."""
    bounds = {}
    for spec in specs:
        name, sep, pair = spec.partition("=")
        lo_text, colon, hi_text = pair.partition(":")
        name = name.strip()
        try:
            if not (sep and colon and name):
                raise ValueError
            lo, hi = float(lo_text), float(hi_text)
        except ValueError:
            raise ConfigError(f"--bounds {spec!r}: expected NAME=LO:HI, e.g. R=10:30") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(f"--bounds {spec!r}: need finite LO < HI")
        if name in bounds:
            raise ConfigError(f"--bounds given twice for {name!r}")
        bounds[name] = (lo, hi)
    return bounds


def _log_scale(value):
    if isinstance(value, bool):
        return value
    return tuple(n.strip() for n in value.split(",") if n.strip())


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .._sim.build import load_scenario

    if args.max_steps < 1:
        raise ConfigError(f"--max-steps must be at least 1, got {args.max_steps}")
    from ._output import FIGURE_FORMATS, check_output_file, check_paths, report_stream

    check_output_file(args.out, "--out")
    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_paths(
        inputs={"scenario": args.scenario, "--log": args.log},
        outputs={"--out": args.out, "--plot": args.plot},
    )
    bounds = parse_bounds(args.bounds)
    scenario = load_scenario(args.scenario)

    from .._identify import UNDETERMINED, identify, plot_identification
    from ._output import to_python

    result = identify(
        scenario,
        args.log,
        args.fit,
        bounds=bounds,
        log_scale=_log_scale(args.log_scale),
        fit_x0=args.fit_x0,
        time_column=args.time,
        input_column=args.input,
        output_column=args.output,
        max_steps=args.max_steps,
    )
    # The fit first: a FITTED.toml or figure that cannot be written leaves it on screen.
    report = report_stream(args.out, args.plot)
    log = result.log
    print(
        f"identified {', '.join(result.params)} of {scenario.plant.name} from {log.source} "
        f"({KINDS[log.kind]}: {len(log)} samples over {log.t[-1] - log.t[0]:g} s; time, "
        f"input, output: {', '.join(log.columns)})",
        file=report,
    )
    width = max(len(n) for n in result.params)
    for name, value in result.params.items():
        err = result.stderr[name]
        start = result.start[name]
        if err == UNDETERMINED:
            text = "undetermined: the data fix only a combination of it with others"
        else:
            text = f"+- {err:.3g} ({100.0 * err / abs(value):.2g} %)" if value else f"+- {err:.3g}"
        print(f"  {name:<{width}}  {value:.8g}  {text}  (start {start:.6g})", file=report)
    for name in result.at_bound:
        lo, hi = result.bounds[name]
        print(
            f"  warning: {name} ended on its bound [{lo:g}, {hi:g}]; widen --bounds", file=report
        )
    print(f"  rmse {result.rmse:.6g}, {result.iterations} iterations", file=report)
    t = result.timing
    print(f"  compile {t['compile_s']:.2f} s, run {t['run_s']:.2f} s", file=report)
    report.flush()
    result.write_toml(args.out)
    if args.plot:
        plot_identification(result, args.plot, title=Path(args.log).name)
    print(f"wrote {args.out}", file=report)
    if args.json:
        print(json.dumps(to_python(result.to_json())), file=report)
    return 0
