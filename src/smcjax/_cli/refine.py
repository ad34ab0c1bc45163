"""``smcjax refine``: gradient refinement of a GAINS.json file's gains."""

import argparse
import dataclasses

from . import _distributed


def register(sub) -> None:
    p = sub.add_parser(
        "refine",
        help="refine tuned gains by gradient steps through the rollout (optax)",
        description="Follow the gradient of the tuner's objective, taken through the "
        "closed-loop rollout, from the gains of GAINS.json, keeping them inside the "
        "[tuning] bounds. The result never costs more than the start.",
    )
    p.add_argument("gains", help="GAINS.json from `smcjax tune` (schema smcjax.gains/1)")
    p.add_argument("--out", required=True, help="REFINED.json to write")
    p.add_argument("--steps", type=int, default=200, help="optimiser steps (default 200)")
    p.add_argument(
        "--optimizer", default="adam", help="adam (default), adamw, nadam, rmsprop, sgd, lbfgs"
    )
    p.add_argument("--lr", type=float, help="learning rate (default: per optimiser)")
    p.add_argument(
        "--clip-norm", type=float, default=1.0, help="gradient clipping norm (default 1.0)"
    )
    p.add_argument(
        "--gradient",
        default="reverse",
        help="reverse (default) or forward mode (O(gains) memory, for large robust grids); "
        "the same derivative either way",
    )
    p.add_argument(
        "--robust", action="store_true", help="refine the [robust] aggregate of the scenario"
    )
    p.add_argument(
        "--devices",
        default="auto",
        help="shard the --robust grid's parameter variants over N JAX devices; auto "
        "(default) and 1: one device (a sharded grid's costs differ in the last bits); with "
        "--distributed, auto is every process's devices",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the result as one JSON object (stdout); progress and warnings on stderr",
    )
    _distributed.add_options(p, check=_check_distributed)
    p.set_defaults(func=run)


def _check_distributed(args) -> None:
    from .._spec.errors import ConfigError

    if not args.robust:
        raise ConfigError(
            "--distributed shards the --robust grid; a nominal refinement has one rollout per "
            "step (drop --distributed, or add --robust)"
        )


# How the infeasible line of a refinement starts (smcjax._spec.schema.infeasible_line).
WHAT_INFEASIBLE = "the refined gains still violate the constraints; the least-violating iterate"


def run(args: argparse.Namespace) -> int:
    from .._spec.errors import ConfigError
    from .._spec.schema import infeasible_note, read_gains_document, scenario_from_gains_document
    from .._tuning.refine import refine, surrogate_scenario
    from .._tuning.robust import format_robust_report, robust_cost, robust_report
    from .._tuning.sharding import device_mesh, parse_devices
    from .._tuning.tune import compile_counts, gains_at_bounds
    from ._output import check_output_file, check_paths, dump_json, print_json, report_stream, warn
    from .tune import (
        INFEASIBLE_STATUS,
        cost_is_ise,
        ise_beside,
        nominal_ise,
        objective_label,
        print_constraints,
        say_infeasible,
        warn_at_bounds,
    )

    # First, before JAX computes anything: join the other processes (--distributed).
    processes = _distributed.start(args)
    out = processes.output(args.out)

    def check():
        check_output_file(out, "--out")
        check_paths(inputs={"gains file": args.gains}, outputs={"--out": out})
        document = read_gains_document(args.gains)
        devices = parse_devices(args.devices)
        if devices != "auto" and devices > 1 and not args.robust:
            raise ConfigError(
                "--devices shards the --robust grid; a nominal refinement has one rollout "
                "per step (use --devices 1)"
            )
        if devices != "auto":
            device_mesh(devices)
        cost_fn = surrogate_fn = smooth = None
        if args.robust:
            # As for tune: a robust grid sharded over several devices differs from the
            # one-device costs in the last bits (docs/scaling.md), and "auto" promises the
            # one-device result, so the grid is sharded only on an explicit --devices N, or
            # over the processes of a distributed run ("auto" is then all their devices).
            grid_devices = 1 if devices == "auto" and not processes.distributed else devices
            scenario, _ = scenario_from_gains_document(document, str(args.gains))
            cost_fn = robust_cost(scenario, devices=grid_devices)
            smooth = surrogate_scenario(scenario)
            if smooth is not None:
                surrogate_fn = robust_cost(smooth, devices=grid_devices)
        return document, cost_fn, surrogate_fn, smooth

    document, cost_fn, surrogate_fn, smooth = processes.checked(check)
    if processes.main and (note := infeasible_note(document)) is not None:
        warn(f"{note}; refinement starts from them")
    progress = None
    if not args.quiet and processes.main:
        from ._progress import ProgressLine

        line = ProgressLine()
        progress = lambda done, total: line.update(done, total, "refine iterates")  # noqa: E731

    result = refine(
        document,
        steps=args.steps,
        optimizer=args.optimizer,
        lr=args.lr,
        clip_norm=args.clip_norm,
        gradient=args.gradient,
        cost_fn=cost_fn,
        surrogate_fn=surrogate_fn,
        source=args.gains,
        progress=progress,
    )
    if smooth is not None:  # the robust cost of the tanh stand-in, not a user's own
        result = dataclasses.replace(
            result,
            surrogate={
                "switching": smooth.controller.switching,
                "boundary": smooth.controller.boundary,
            },
        )
    document_out = result.to_json()
    if args.robust:
        document_out["robust"] = robust_report(result.scenario, result.gains)

    scenario = result.scenario
    objective = objective_label(scenario, args.robust)
    plain = cost_is_ise(scenario, args.robust)
    if plain:
        start_ise, final_ise = result.start_cost, result.final_cost
    else:
        start_ise = nominal_ise(scenario, result.start_gains)
        final_ise = start_ise if not result.improved else nominal_ise(scenario, result.gains)
    change = 100.0 * (1.0 - result.final_cost / result.start_cost) if result.start_cost else 0.0
    at_bounds = gains_at_bounds(scenario, result.gains)
    if processes.main:
        warn_at_bounds(at_bounds, "refined" if result.improved else "start")
    t = result.timing
    devices = cost_fn.costs.devices if cost_fn is not None else 1
    status = 0 if result.feasible else INFEASIBLE_STATUS
    checked = (
        {}
        if result.constraints is None
        else {"feasible": result.feasible, "constraints": result.constraints}
    )
    # The result first: a REFINED.json that cannot be written leaves the gains on screen.
    report = processes.stream(report_stream(out))
    if args.json:
        print_json(
            {
                "out": str(out),
                "refined": list(result.names),
                "gains": result.gains,
                "start_gains": result.start_gains,
                "cost": result.final_cost,
                "start_cost": result.start_cost,
                "change_percent": change,
                "improved": result.improved,
                "objective": objective,
                "ise": final_ise,
                "start_ise": start_ise,
                "at_bounds": at_bounds,
                "optimizer": result.optimizer,
                "steps": result.steps,
                "gradient": result.gradient,
                "surrogate": result.surrogate,
                "timing": {**t, "devices": devices},
                **({"robust": document_out["robust"]} if args.robust else {}),
                **checked,
            },
            file=report,
        )
        if processes.main:
            say_infeasible(result.constraints, WHAT_INFEASIBLE)
        if out is not None:
            dump_json(document_out, out)
        return status
    print(
        f"refined {', '.join(result.names)} with {result.optimizer} ({result.steps} steps, "
        f"{result.gradient}-mode gradient)",
        file=report,
    )
    if result.surrogate is not None:
        print(
            f"  gradient of the {result.surrogate['switching']} surrogate (phi = "
            f"{result.surrogate['boundary']:g}); the costs are the sign law's",
            file=report,
        )
    for name, value in result.gains.items():
        print(f"  {name:<6} {value:.8g}", file=report)
    print(
        f"  cost ({objective}) {result.start_cost:.8g} -> {result.final_cost:.8g} "
        f"({change:.2f} %)"
        + ("" if plain else ise_beside(f"{start_ise:.8g} -> {final_ise:.8g}", args.robust)),
        file=report,
    )
    if not result.improved:
        print("  no step improved on the start: the start gains are kept", file=report)
    if result.constraints is not None:
        print_constraints(result.constraints, report)
    print(
        f"  compile {t['compile_s']:.2f} s ({compile_counts(t)}), run {t['run_s']:.2f} s on "
        f"{devices} device{'s' if devices > 1 else ''}",
        file=report,
    )
    if args.robust:
        print(format_robust_report(document_out["robust"]), file=report)
    report.flush()
    if processes.main:
        say_infeasible(result.constraints, WHAT_INFEASIBLE)
    if out is not None:
        dump_json(document_out, out)
        print(f"wrote {out}", file=report)
    return status
