"""``smcjax simulate``: one closed-loop rollout from a scenario file."""

import argparse
import json
import math
from pathlib import Path

from .._errors import ConfigError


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
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.set_defaults(func=run)


def load_gains_file(path) -> dict:
    """The ``gains`` of a GAINS.json file (schema smcjax.gains/1), validated for finiteness."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as err:
        raise ConfigError(f"cannot read gains file {str(path)!r}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise ConfigError(f"gains file {str(path)!r} is not valid JSON: {err.msg}") from None
    if not isinstance(data, dict) or data.get("schema") != "smcjax.gains/1":
        found = data.get("schema") if isinstance(data, dict) else None
        raise ConfigError(
            f"gains file {str(path)!r} has schema {found!r}; expected 'smcjax.gains/1'"
        )
    gains = data.get("gains")
    if not isinstance(gains, dict) or not gains:
        raise ConfigError(f"gains file {str(path)!r} has no 'gains' table")
    for name, value in gains.items():
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ConfigError(
                f"gain {name} in {str(path)!r} must be a finite number, got {value!r}"
            )
    return data


def run(args: argparse.Namespace) -> int:
    from .._scenario import load_scenario
    from ._output import FIGURE_FORMATS, check_distinct, check_output_file

    check_output_file(args.out, "--out")
    check_output_file(args.plot, "--plot", formats=FIGURE_FORMATS)
    check_distinct(**{"--out": args.out, "--plot": args.plot})
    scenario = load_scenario(args.scenario)
    if args.gains:
        data = load_gains_file(args.gains)
        if data.get("controller", scenario.controller.name) != scenario.controller.name:
            raise ConfigError(
                f"gains file is for controller {data.get('controller')!r}, the scenario uses "
                f"{scenario.controller.name!r}"
            )
        unknown = sorted(set(data["gains"]) - set(scenario.controller.gains))
        if unknown:
            raise ConfigError(
                f"gains file has gain {', '.join(map(repr, unknown))} that controller "
                f"{scenario.controller.name!r} does not have"
            )
        scenario = scenario.replace(gains=data["gains"])
    if args.mode:
        scenario = scenario.replace(mode=args.mode)
    if scenario.simulation.mode == "sampled" and scenario.simulation.sample_time is None:
        raise ConfigError("mode 'sampled' needs [simulation].sample_time")

    from .._cost import objective_value
    from .._simulate import simulate
    from ._output import format_metrics, metrics_dict, to_python, write_trace_csv

    system, params, x0, config = scenario.build()
    solution = simulate(system, scenario.controller.gains, params, x0, config)
    write_trace_csv(args.out, system.plant.state_names, solution)
    metrics = metrics_dict(solution.metrics)
    metrics["cost"] = float(
        objective_value(
            solution.metrics, scenario.tuning.objective, scenario.tuning.weights, config.t1
        )
    )
    metrics["objective"] = scenario.tuning.objective
    if args.plot:
        from ..plot import plot_response

        plot_response(
            solution, system.plant.state_names, args.plot, title=Path(args.scenario).stem
        )
    if args.json:
        print(json.dumps(to_python(metrics)))
    else:
        print(format_metrics(metrics))
        if metrics["diverged"]:
            print(f"warning: the rollout diverged at t = {metrics['divergence_time']:.6g} s")
    return 0
