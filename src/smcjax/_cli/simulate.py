"""``smcjax simulate``: one closed-loop rollout from a scenario file."""

import argparse
from pathlib import Path

from .._spec.errors import ConfigError
from .._spec.schema import (
    constraint_report,
    document_gains,
    format_constraint_report,
    infeasible_note,
    load_scenario,
    read_gains_document,
)
from .._spec.text import cut


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a scenario and write its trace and metrics",
        description="Simulate the closed loop of SCENARIO.toml, write one CSV row per step "
        "and print the metrics.",
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md)")
    p.add_argument("--gains", help="GAINS.json from `smcjax tune` or `smcjax refine`")
    p.add_argument("--mode", choices=("continuous", "sampled"), help="override [simulation].mode")
    p.add_argument("--out", required=True, help="trace CSV to write")
    p.add_argument("--plot", help="PNG of the response, error and control")
    p.add_argument(
        "--export-noise",
        metavar="FILE",
        help="write the [sensor] noise realisation the run draws (CSV k,t,<signal>: one row "
        "per sample, sigma*xi before quantisation) for a replay in the NumPy bridge "
        "(docs/tank-bridge.md)",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ._output import FIGURE_FORMATS, check_output_file, check_paths, report_stream

    check_output_file(args.out, "--out")
    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_output_file(args.export_noise, "--export-noise")
    check_paths(
        inputs={"scenario": args.scenario, "--gains file": args.gains},
        outputs={"--out": args.out, "--plot": args.plot, "--export-noise": args.export_noise},
    )
    scenario = load_scenario(args.scenario)
    note = None
    if args.gains:
        document = read_gains_document(args.gains)
        gains = document_gains(document, scenario.controller.info, cut(str(args.gains)))
        scenario = scenario.replace(gains=gains)
        note = infeasible_note(document)
    if args.mode:
        scenario = scenario.replace(mode=args.mode)
    if scenario.simulation.mode == "sampled" and scenario.simulation.sample_time is None:
        raise ConfigError("mode 'sampled' needs [simulation].sample_time")
    if args.export_noise and scenario.sensor is None:
        raise ConfigError(
            "--export-noise needs a [sensor] table in the scenario: without one the run draws "
            "no noise"
        )

    from .._sim.build import build_closed_loop
    from .._sim.simulate import simulate
    from .._tuning.cost import objective_value
    from .._tuning.tune import objective_text
    from ._output import format_metrics, metrics_dict, print_json, warn, write_trace_csv

    line = None
    if not args.quiet:
        from ._progress import ProgressLine

        line = ProgressLine()
    system, params, x0, config = build_closed_loop(scenario)
    solution = simulate(
        system,
        scenario.controller.gains,
        params,
        x0,
        config,
        progress=None if line is None else lambda done, n: line.update(done, n, "simulate steps"),
    )
    metrics = metrics_dict(solution.metrics)
    tuning = scenario.tuning
    metrics["cost"] = float(
        objective_value(solution.metrics, tuning.objective, tuning.weights, config.t1)
    )
    metrics["objective"] = objective_text(tuning.objective, tuning.weights)
    checked = None
    if tuning.constraints:  # this rollout's metrics against [tuning] constraints
        checked = constraint_report(metrics, tuning.constraints, config.t1)
    # The metrics first: a trace or figure that cannot be written leaves them on screen.
    report = report_stream(args.out, args.plot)
    if note is not None:
        warn(note)
    if metrics["diverged"]:
        warn(f"the rollout diverged at t = {metrics['divergence_time']:.6g} s")
    if args.json:
        print_json(
            metrics if checked is None else {**metrics, "constraints": checked}, file=report
        )
    else:
        print(format_metrics(metrics), file=report)
        if checked is not None:
            holding = sum(entry["holds"] for entry in checked["constraints"].values())
            print(f"constraints: {holding} of {len(checked['constraints'])} hold", file=report)
            for text in format_constraint_report(checked):
                print(f"  {text}", file=report)
    report.flush()
    write_trace_csv(
        args.out,
        system,
        solution,
        progress=None if line is None else lambda done, n: line.update(done, n, "write rows"),
    )
    if args.export_noise:
        from .._sim.build import sensor_noise
        from .._spec.noise import write_noise

        times, noise = sensor_noise(scenario)
        measure = () if scenario.sensor is None else scenario.sensor.measure
        write_noise(args.export_noise, measure, times.tolist(), noise.tolist())
    if args.plot:
        from ..plot import plot_response

        plot_response(
            solution, system.plant.state_names, args.plot, title=Path(args.scenario).stem
        )
    return 0
