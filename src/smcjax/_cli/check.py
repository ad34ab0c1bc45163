"""``smcjax check``: validate a scenario (and a gains file against it) without running it.

The scenario goes through the schema every command uses (docs/scenario.md), its plant and
controller are resolved and its closed loop built (a ``"module:attribute"`` plant is imported
and constructed), and a GAINS.json is checked by the rule of every gains reader
(``simulate --gains``, ``refine``, ``tank run``). Nothing is simulated: the command prints
what would run and exits 0, or prints one line and exits 2.
"""

import argparse

EPILOG = """\
examples:
  smcjax check examples/conical_tank_leak.toml
  smcjax check vdp.toml GAINS.json --json
"""


def register(sub) -> None:
    p = sub.add_parser(
        "check",
        help="validate a scenario (and a gains file) without running it",
        description="Load SCENARIO.toml through the schema, resolve its plant and controller "
        "and build its closed loop, check GAINS.json against it if given, and report what "
        "would run; exit 0, or one error line and exit 2. Nothing is simulated.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md)")
    p.add_argument("gains", nargs="?", help="GAINS.json to check against the scenario")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=run)


def robust_grid_size(robust: dict) -> int:
    """Scenarios of a resolved ``[robust]`` table: parameter variants (2^k corners or the
    Latin-hypercube samples) times disturbance variants (the scenario's own if none); 0 for
    a table with only a ``distribution`` (no tuning grid)."""
    if not robust["vary"] and "disturbances" not in robust:
        return 0
    variants = 2 ** len(robust["vary"]) if robust["method"] == "corners" else robust["samples"]
    return variants * len(robust.get("disturbances", [None]))


def _numbers(values: dict) -> str:
    return ", ".join(f"{name} = {value:g}" for name, value in values.items()) or "(none)"


def _distribution(distribution: dict) -> str:
    """``m normal(std 5 %), l uniform(+-10 %)``: a ``[robust] distribution``."""
    return ", ".join(
        f"{n} normal(std {100 * d['std']:g} %)"
        if d["kind"] == "normal"
        else f"{n} uniform(+-{100 * d['rel']:g} %)"
        for n, d in distribution.items()
    )


def _signal(spec) -> str:
    fields = spec.to_dict()
    kind = fields.pop("kind")
    if kind == "sum":
        return "sum of " + ", ".join(_signal_dict(term) for term in fields["terms"])
    return _signal_dict({"kind": kind, **fields})


def _settings(values: dict) -> str:
    return ", ".join(
        f"{k} {v:g}" if isinstance(v, float) and not isinstance(v, bool) else f"{k} {v}"
        for k, v in values.items()
    )


def _signal_dict(fields: dict) -> str:
    fields = dict(fields)
    kind = fields.pop("kind")
    shown = _settings(fields)
    return f"{kind} ({shown})" if shown else kind


def report(scenario, gains_path=None) -> dict:
    """What ``scenario`` (with the gains of ``gains_path``, if given) would run.

    Raises
    ------
    ConfigError
        The first problem found, in one line.
    """
    from .._sim.build import build_closed_loop
    from .._spec.schema import document_gains, infeasible_note, read_gains_document
    from .._spec.text import cut
    from .._tuning.tune import objective_text

    notes = []
    gains_source = "the scenario"
    if gains_path is not None:
        document = read_gains_document(gains_path)
        gains = document_gains(document, scenario.controller.info, cut(str(gains_path)))
        scenario = scenario.replace(gains=gains)
        gains_source = str(gains_path)
        if (infeasible := infeasible_note(document)) is not None:
            notes.append(infeasible)
        tuned_on = document.get("scenario")
        if isinstance(tuned_on, dict):
            here = scenario.to_dict()

            def without_gains(table, data):
                value = data.get(table)
                if table == "controller" and isinstance(value, dict):
                    return {k: v for k, v in value.items() if k != "gains"}
                return value

            differ = sorted(
                str(table)
                for table in set(here) | set(tuned_on)
                if without_gains(table, here) != without_gains(table, tuned_on)
            )
            if differ:
                notes.append(
                    "the gains were tuned on a scenario that differs from this one in "
                    + ", ".join(f"[{t}]" for t in differ)
                )
    # Building the loop resolves the plant and the controller (imports a user's module).
    system, params, x0, config = build_closed_loop(scenario)
    sim, tuning, controller = scenario.simulation, scenario.tuning, scenario.controller
    for name, (lo, hi) in tuning.bounds.items():
        value = controller.gains[name]
        if not lo <= value <= hi:
            notes.append(
                f"gain {name} = {value:g} lies outside its [tuning] bounds [{lo:g}, {hi:g}]; "
                "refine would refuse it"
            )
    settings = {
        "switching": controller.switching,
        "boundary": controller.boundary,
        "alpha": controller.alpha,
        # A choice at its default is not shown, as Scenario.to_dict leaves it out.
        **{
            key: controller.settings[key]
            for key, setting in controller.info.settings.items()
            if not (setting.choices and controller.settings[key] == setting.default)
        },
    }
    if controller.u_limit is not None:
        settings["u_limit"] = controller.u_limit
    out = {
        "scenario": str(scenario.source),
        "plant": {
            "name": scenario.plant.name,
            "states": list(system.plant.state_names),
            "params": scenario.plant.nominal()._asdict(),
            "scale": dict(scenario.plant.scale),
        },
        "controller": {"name": controller.name, **settings},
        "gains": dict(controller.gains),
        "gains_source": gains_source,
        "reference": _signal(scenario.reference),
        "disturbance": _signal(scenario.disturbance),
        "simulation": {
            "solver": sim.solver,
            "mode": sim.mode,
            "dt": sim.dt,
            "t1": sim.t1,
            "sample_time": sim.sample_time,
            "steps": config.num_steps,
            "x0": list(sim.x0),
        },
        "tuning": None,
        "robust": None,
        "notes": notes,
    }
    if tuning.bounds:
        out["tuning"] = {
            "bounds": {name: list(pair) for name, pair in tuning.bounds.items()},
            "log_scale": list(tuning.log_scale),
            "objective": objective_text(tuning.objective, tuning.weights),
        }
        if tuning.constraints:
            out["tuning"]["constraints"] = dict(tuning.constraints)
        if tuning.objectives:  # a Pareto tune (docs/scenario.md)
            out["tuning"]["objectives"] = list(tuning.objectives)
    if scenario.robust:
        robust = scenario.robust
        out["robust"] = {
            "scenarios": robust_grid_size(robust),
            "method": robust["method"],
            "vary": dict(robust["vary"]),
            "disturbances": len(robust.get("disturbances", [None])),
            "aggregate": robust["aggregate"],
        }
        if "distribution" in robust:  # what validate and sensitivity sample
            out["robust"]["distribution"] = dict(robust["distribution"])
    return out


def format_report(out: dict) -> str:
    sim = out["simulation"]
    held = f", u held over {sim['sample_time']:g} s" if sim["mode"] == "sampled" else ""
    controller = dict(out["controller"])
    name = controller.pop("name")
    lines = [
        f"{out['scenario']}: valid",
        f"  plant        {out['plant']['name']} (states {', '.join(out['plant']['states'])}; "
        f"{_numbers(out['plant']['params'])})",
        f"  controller   {name} ({_settings(controller)})",
        f"  gains        {_numbers(out['gains'])} (from {out['gains_source']})",
        f"  reference    {out['reference']}",
        f"  disturbance  {out['disturbance']}",
        f"  simulation   {sim['solver']}, {sim['mode']}{held}, dt = {sim['dt']:g} s, "
        f"t1 = {sim['t1']:g} s: {sim['steps']:,} steps",
    ]
    tuning = out["tuning"]
    if tuning is None:
        lines.append("  tuning       none (`smcjax tune` needs [tuning] bounds)")
    else:
        bounds = ", ".join(
            f"{n} in [{lo:g}, {hi:g}]{' (log)' if n in tuning['log_scale'] else ''}"
            for n, (lo, hi) in tuning["bounds"].items()
        )
        limits = ", ".join(f"{n} <= {b:g}" for n, b in tuning.get("constraints", {}).items())
        lines.append(
            f"  tuning       {bounds}; objective {tuning['objective']}"
            + (f"; constraints {limits}" if limits else "")
            + (
                f"; Pareto front of {', '.join(tuning['objectives'])}"
                if tuning.get("objectives")
                else ""
            )
        )
    robust = out["robust"]
    if robust is None:
        lines.append("  robust       none (`--robust` needs a [robust] table)")
    else:
        varied = ", ".join(f"{n} +-{100 * f:g} %" for n, f in robust["vary"].items())
        sampled = (
            f"distribution {_distribution(robust['distribution'])}"
            if "distribution" in robust
            else ""
        )
        if robust["scenarios"] == 0:
            lines.append(f"  robust       no tuning grid; {sampled} (validate, sensitivity)")
        else:
            lines.append(
                f"  robust       {robust['scenarios']:,} scenarios ({robust['method']}"
                f"{' of ' + varied if varied else ''}; {robust['disturbances']} disturbance "
                f"variant{'s' if robust['disturbances'] > 1 else ''}), aggregate "
                f"{robust['aggregate']}" + (f"; {sampled}" if sampled else "")
            )
    lines += [f"  note: {note}" for note in out["notes"]]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from .._spec.schema import load_scenario
    from ._output import print_json

    out = report(load_scenario(args.scenario), args.gains)
    if args.json:
        print_json(out)
    else:
        print(format_report(out))
    return 0
