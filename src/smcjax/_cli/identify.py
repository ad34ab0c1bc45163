"""``smcjax identify``: fit a scenario's plant parameters to a logged run."""

import argparse
import json
import math
import sys
import threading
import time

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

A poor fit (residuals over twice the noise, residuals not white, a parameter held on its
bound; docs/identify.md, "Fit quality") is written all the same (exit 0) with a one-line
warning on stderr: its standard errors do not hold.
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
    p.add_argument(
        "--noise",
        type=float,
        metavar="SIGMA",
        help="the output's noise level (standard deviation) to judge the residuals against "
        "(default: estimated from the residuals)",
    )
    p.add_argument("--plot", metavar="FIG.png", help="fitted vs measured output")
    p.add_argument(
        "--json",
        action="store_true",
        help='print {"params", "stderr", "correlation", "rmse", "iterations", "quality"} as '
        "the last line",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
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


class FitProgress:
    """A progress line on stderr every ``every`` seconds while a fit runs: its current stage
    (``identify(progress=...)``) and the time since it began. A fit shorter than ``every``
    prints nothing; on a terminal the line is rewritten in place.

    The compiled solve gives no sign of life until it returns, so the line comes from a
    thread beside it.
    """

    def __init__(self, every: float = 5.0, stream=None):
        self.every = every
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.stage = "starting"
        self.written = False
        self.begin = time.perf_counter()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, name="identify-progress", daemon=True)
        self.thread.start()

    def __call__(self, stage: str) -> None:
        self.stage = stage

    def _run(self) -> None:
        while not self.done.wait(self.every):
            text = f"identify: {self.stage}, {time.perf_counter() - self.begin:.0f} s"
            self.stream.write(("\r\033[K" + text) if self.tty else text + "\n")
            self.stream.flush()
            self.written = True

    def close(self) -> None:
        """Stop the line (and end it on a terminal)."""
        self.done.set()
        self.thread.join()
        if self.tty and self.written:
            self.stream.write("\n")
            self.stream.flush()


def _unfound_modules(scenario, out) -> list:
    """The ``"module:attribute"`` plant or controller names of ``scenario`` found beside its
    file but not beside ``out``: FITTED.toml loads them only with that folder on sys.path."""
    from pathlib import Path

    from .._spec.user_code import module_beside

    if scenario.source is None:
        return []
    here, there = Path(scenario.source).resolve().parent, Path(out).resolve().parent
    names = (scenario.plant.name, scenario.controller.name)
    return [
        name
        for name in names
        if ":" in name and module_beside(name, here) and not module_beside(name, there)
    ]


def _stderr_text(result, name) -> str:
    from .._identify import AT_BOUND, UNDETERMINED

    err, value = result.stderr[name], result.params[name]
    if err == UNDETERMINED and name in result.insensitive:
        return (
            "undetermined: the output hardly depends on it (held a factor 2 away, the fit is "
            f"worse by {result.insensitive[name]:.2g} of the residual variance); kept at its start"
        )
    if err == UNDETERMINED:
        return "undetermined: the data fix only a combination of it with others"
    if err == AT_BOUND:
        side, _ = result.quality.at_bound[name]
        return f"held on its {side} bound: the data want it beyond; widen --bounds"
    return f"+- {err:.3g} ({100.0 * err / abs(value):.2g} %)" if value else f"+- {err:.3g}"


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .._spec.schema import load_scenario

    if args.max_steps < 1:
        raise ConfigError(f"--max-steps must be at least 1, got {args.max_steps}")
    if args.noise is not None and not (math.isfinite(args.noise) and args.noise > 0):
        raise ConfigError(f"--noise must be a positive number, got {args.noise:g}")
    from ._output import FIGURE_FORMATS, check_output_file, check_paths, report_stream

    check_output_file(args.out, "--out")
    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_paths(
        inputs={"scenario": args.scenario, "--log": args.log},
        outputs={"--out": args.out, "--plot": args.plot},
    )
    out = Path(args.out)
    bounds = parse_bounds(args.bounds)
    scenario = load_scenario(args.scenario)

    from .._identify import identify, plot_identification
    from ._output import to_python

    progress = None if args.quiet else FitProgress()
    try:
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
            noise=args.noise,
            max_steps=args.max_steps,
            progress=progress,
        )
    finally:
        if progress is not None:
            progress.close()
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
        start = result.start[name]
        print(
            f"  {name:<{width}}  {value:.8g}  {_stderr_text(result, name)}  (start {start:.6g})",
            file=report,
        )
    quality = result.quality
    print(f"  rmse {result.rmse:.6g}, {result.iterations} iterations", file=report)
    if quality.exact:
        print(
            "  residuals at the rounding level: the model reproduces the log exactly", file=report
        )
    else:
        how = "given" if quality.noise_given else "estimated from the residuals"
        print(
            f"  noise {quality.noise:.3g} ({how}): rmse {quality.rmse_over_noise:.3g} times it "
            f"(limit {quality.rmse_over_noise_limit:g}); residuals "
            f"{'white' if quality.white else 'not white'} (lag-1 autocorrelation "
            f"{quality.lag1:.3f}, limit {quality.lag1_limit:.3f})",
            file=report,
        )
    t = result.timing
    print(f"  compile {t['compile_s']:.2f} s, run {t['run_s']:.2f} s", file=report)
    report.flush()
    result.write_toml(out)
    if args.plot:
        plot_identification(result, args.plot, title=Path(args.log).name)
    print(f"wrote {out}", file=report)
    for name in _unfound_modules(scenario, out):
        print(
            f"  note: {out.name} names {name!r}, whose module is beside {args.scenario}, not "
            f"beside {out}: load it with that folder on PYTHONPATH",
            file=report,
        )
    if quality.poor:
        print(f"smcjax: warning: {quality.warning()}", file=sys.stderr)
    if args.json:
        print(json.dumps(to_python(result.to_json())), file=report)
    return 0
