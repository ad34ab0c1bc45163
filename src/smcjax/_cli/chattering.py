"""``smcjax chattering``: the limit cycle of a scenario's switching law, predicted by its
describing function and measured on its simulation (docs/derivations.md, "Chattering
prediction"); with ``--sweep-lags`` / ``--sweep-sample-times``, over a grid of both."""

import argparse
import math

EPILOG = """\
examples (vdp_st_lag.toml: a scenario with an [actuator] lag, docs/cli.md):
  smcjax chattering vdp_st_lag.toml
  smcjax chattering vdp_st_lag.toml --json --plot chattering.png
  smcjax chattering examples/super_twisting_van_der_pol.toml --sweep-lags 0.005,0.01,0.02 \
      --sweep-sample-times 0,0.001 --plot sweep.png
"""


def seconds_list(text: str) -> list:
    """An argparse ``type``: comma-separated seconds, each a finite number >= 0."""
    values = []
    for item in text.split(","):
        try:
            value = float(item)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated seconds, got {item.strip()[:40]!r}"
            ) from None
        if not (math.isfinite(value) and value >= 0):
            raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {item.strip()[:40]}")
        values.append(value)
    return values


seconds_list.__name__ = "list of seconds"


def start_time(text: str) -> float:
    """An argparse ``type``: a finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text[:40]!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds, got {text[:40]}")
    return value


start_time.__name__ = "seconds"


def register(sub) -> None:
    p = sub.add_parser(
        "chattering",
        help="predict the switching law's limit cycle and measure it on the simulation",
        description="Predict the chattering (frequency and first-harmonic amplitudes of s and "
        "u) of SCENARIO.toml's switching law behind its actuator lag, sample-and-hold and "
        "sensor delay by the describing function's harmonic balance, and measure the same on "
        "the steady state of its simulation. With --sweep-lags or --sweep-sample-times, also "
        "over a grid of both (one vmapped rollout).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md)")
    p.add_argument("--gains", help="GAINS.json from `smcjax tune` or `smcjax refine`")
    p.add_argument(
        "--start",
        type=start_time,
        help="start of the steady window [s] measured (default: half the horizon)",
    )
    p.add_argument(
        "--sweep-lags",
        type=seconds_list,
        help="comma-separated actuator lags [s] to sweep (default: the scenario's)",
    )
    p.add_argument(
        "--sweep-sample-times",
        type=seconds_list,
        help="comma-separated sample times [s] to sweep, 0 for continuous (default: the "
        "scenario's)",
    )
    p.add_argument(
        "--plot",
        help="figure: the steady window against the prediction, or the sweep's amplitudes "
        "and frequencies against the lag",
    )
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def _number(value) -> str:
    return (
        "-"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else f"{value:.6g}"
    )


def format_report(result) -> str:
    """The human-readable report of a :class:`~smcjax._chattering.predict.Chattering`."""
    cause = result.cause
    parts = [f"lag {cause.lag:g} s" if cause.lag is not None else "no lag"]
    if cause.sample_time is not None:
        parts.append(f"sampled at {cause.sample_time:g} s")
    if cause.delay:
        parts.append(f"delay {cause.delay:g} s")
    lines = [
        f"{result.law}: {result.describes}, behind {', '.join(parts)}",
        f"{'':<10} {'frequency [rad/s]':>18} {'amplitude s':>12} {'amplitude u':>12}",
    ]
    for label, cycle in (("predicted", result.predicted), ("simulated", result.simulated)):
        if cycle.frequency is None:
            lines.append(f"{label:<10} none: {cycle.reason}")
        else:
            lines.append(
                f"{label:<10} {_number(cycle.frequency):>18} {_number(cycle.amplitude_s):>12} "
                f"{_number(cycle.amplitude_u):>12}"
            )
    lines.append(f"(simulated: the steady window from {result.start:g} s)")
    return "\n".join(lines)


def format_sweep(sweep) -> str:
    """The sweep as a table: one row per grid point."""
    lines = [
        f"{'lag [s]':>10} {'T_s [s]':>10} {'freq pred':>11} {'freq sim':>11} "
        f"{'A_s pred':>11} {'A_s sim':>11} {'A_u pred':>11} {'A_u sim':>11}"
    ]
    for i, lag in enumerate(sweep.lags):
        for j, T in enumerate(sweep.sample_times):
            cells = [
                sweep.predicted["frequency"][i, j],
                sweep.simulated["frequency"][i, j],
                sweep.predicted["amplitude_s"][i, j],
                sweep.simulated["amplitude_s"][i, j],
                sweep.predicted["amplitude_u"][i, j],
                sweep.simulated["amplitude_u"][i, j],
            ]
            row = f"{lag:>10.4g} {('cont.' if T == 0 else f'{T:.4g}'):>10} "
            lines.append(row + " ".join(f"{_number(float(c)):>11}" for c in cells))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from .._spec.schema import document_gains, load_scenario, read_gains_document
    from .._spec.text import cut
    from ._output import FIGURE_FORMATS, check_output_file, check_paths, print_json, warn

    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_paths(
        inputs={"scenario": args.scenario, "--gains file": args.gains},
        outputs={"--plot": args.plot},
    )
    scenario = load_scenario(args.scenario)
    if args.gains:
        document = read_gains_document(args.gains)
        gains = document_gains(document, scenario.controller.info, cut(str(args.gains)))
        scenario = scenario.replace(gains=gains)
    sweeping = args.sweep_lags is not None or args.sweep_sample_times is not None
    lagged = None
    if args.sweep_lags and scenario.actuator is None:
        # A scenario without [actuator]: the single prediction is the sweep's first lag's
        # (said in a note), so that any scenario can be swept over lags as it is.
        from .._spec.schema import scenario_from_dict

        data = scenario.to_dict()
        data["actuator"] = {"lag": args.sweep_lags[0]}
        lagged, scenario = args.sweep_lags[0], scenario_from_dict(data, scenario.source)

    from .._chattering.loops import switching_loop
    from .._chattering.predict import cycle_cause, steady_start

    # Every check before the first rollout: bad input costs no simulation.
    switching_loop(scenario.controller)
    cause = cycle_cause(scenario)
    steady_start(scenario, args.start)
    if sweeping:
        from .._chattering.sweep import check_grid, check_sweep_scenario

        lags = args.sweep_lags or ([cause.lag] if cause.lag is not None else None)
        if lags is None:
            from .._spec.errors import ConfigError

            raise ConfigError("the scenario has no [actuator] lag: give --sweep-lags")
        sample_times = args.sweep_sample_times or [cause.sample_time or 0.0]
        check_sweep_scenario(scenario)
        check_grid(scenario, lags, sample_times)

    from .._chattering.predict import chattering

    line = None
    if not args.quiet:
        from ._progress import ProgressLine

        line = ProgressLine()
    result = chattering(
        scenario,
        start=args.start,
        progress=None if line is None else lambda done, n: line.update(done, n, "simulate steps"),
    )
    sweep = None
    if sweeping:
        from .._chattering.sweep import chattering_sweep

        sweep = chattering_sweep(scenario, lags, sample_times, start=args.start)
    if lagged is not None:
        warn(
            f"the scenario has no [actuator]; its prediction is at the first swept lag, "
            f"{lagged:g} s"
        )
    for note in result.notes:
        warn(note)
    if args.json:
        document = result.to_dict()
        if sweep is not None:
            document["sweep"] = sweep.to_dict()
        print_json(document)
    else:
        print(format_report(result))
        if sweep is not None:
            print(format_sweep(sweep))
    if args.plot:
        from ..plot import plot_chattering, plot_chattering_sweep

        if sweep is not None:
            plot_chattering_sweep(sweep, args.plot)
        else:
            plot_chattering(result, args.plot)
    return 0
