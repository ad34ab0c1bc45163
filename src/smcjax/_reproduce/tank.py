"""Case 6: conical-tank level control with a leak opened mid-run (Figure 5.9, the
experimental settling time of 29 s), with the set-point's feasibility stated."""

import math

import numpy as np

from .._spec.errors import ConfigError
from .._spec.schema import scenario_from_dict
from ..plot import plot_signals
from .context import STATED, TUNED, Context
from .laws import PI_SMC, compare_laws, gains_text, objective_text, solver_text
from .report import Section, Table
from .runs import max_abs_error, window_settling_time, with_settings

KEY = "tank"
SCENARIO = "conical_tank_leak.toml"
LOOPS = 1  # compared loops registered (robustness revisits them)
STEPS = LOOPS
THESIS_SETTLING_TIME = 29.0
TABLE_5_1_INFLOW = 400.0 * 1000.0 / 3600.0  # 400 LPH in cm^3/s
SETPOINTS = (20.0, 30.0, 35.0, 40.0, 45.0)


def holdable_level(params, outflow_coefficient) -> float:
    """The highest level the largest inflow holds against ``coefficient * sqrt(h)``."""
    return float(min(params.H, (params.F_in_max / outflow_coefficient) ** 2))


def measures(run, scenario) -> dict:
    sim, params = scenario.simulation, scenario.plant.parameters()
    h0, target = sim.x0[0], scenario.reference.fields["value"]
    scale = abs(target - h0)
    leak_start = params.leak_start
    at_limit = np.isclose(run.u, params.F_in_max, rtol=1e-9)
    return {
        "settling_time": window_settling_time(run, 0.0, leak_start, sim.band, scale),
        "overshoot": run.metrics["overshoot"],
        "ise": run.metrics["ise"],
        "leak_drop": max_abs_error(run, leak_start),
        "leak_recovery": window_settling_time(run, leak_start, sim.t1 + sim.dt, sim.band, scale),
        "pump_at_max_s": float(np.count_nonzero(at_limit) * sim.dt),
        "steady_state_inflow": float(np.mean(run.u[run.ts >= 0.9 * sim.t1])),
        "chattering": run.metrics["chattering"],
        "lyapunov_fraction": run.metrics["lyapunov_fraction"],
    }


def run(ctx: Context) -> Section:
    scenario = ctx.scenario(SCENARIO)
    sim, params = scenario.simulation, scenario.plant.parameters()
    loop = compare_laws(ctx, "conical tank", scenario, (PI_SMC,))["pi_smc"]
    target, h0 = scenario.reference.fields["value"], sim.x0[0]
    feasibility = {
        "F_in_max": params.F_in_max,
        "holdable_without_leak": holdable_level(params, params.discharge),
        "holdable_with_leak": holdable_level(params, params.discharge + params.leak),
        "table_5_1_inflow": TABLE_5_1_INFLOW,
        "table_5_1_holdable": float(min(params.H, (TABLE_5_1_INFLOW / params.discharge) ** 2)),
        "table_5_1_refusal": _table_5_1_refusal(scenario),
    }
    section = Section(KEY, "Case 6: conical tank with a leak (Figure 5.9, settling time 29 s)")
    section.text(
        f"Scenario `{scenario.source}`: level from {h0:g} cm to the set-point {target:g} cm, "
        f"F_in in [0, {params.F_in_max:.6g}] cm^3/s (the pump's 1500 LPH), outflow "
        f"{params.discharge:g} sqrt(h), a leak {params.leak:g} sqrt(h) from t = "
        f"{params.leak_start:g} s that the controller's model does not know, {solver_text(sim)}, "
        f"t1 = {sim.t1:g} s. Objective: {objective_text(scenario.tuning)}.",
        "**Feasibility.** The pump holds at most (F_in_max / discharge)^2 = "
        f"{feasibility['holdable_without_leak']:.1f} cm, and "
        f"{feasibility['holdable_with_leak']:.1f} cm with the leak open, so {target:g} cm is "
        "feasible throughout. With Table 5.1's 400 LPH "
        f"({TABLE_5_1_INFLOW:.1f} cm^3/s) the limit is {feasibility['table_5_1_holdable']:.2f} "
        f"cm and smcjax refuses the scenario: *{feasibility['table_5_1_refusal']}*",
    )
    gains = section.table(Table("Gains", ["law", "stated", "origin", "MPSO-tuned"], []))
    gains.add(
        PI_SMC.label, gains_text(loop.gains[STATED]), PI_SMC.origin, gains_text(loop.gains[TUNED])
    )
    table = section.table(
        Table(
            "Level control, thesis beside smcjax",
            [
                "gains",
                "settling time [s]",
                "overshoot [cm]",
                "ISE [cm^2 s]",
                "leak: max |e| [cm]",
                "leak: recovery [s]",
                "pump at F_in_max [s]",
                "inflow at the end [cm^3/s]",
                "chattering TV(u) [cm^3/s]",
            ],
            [],
            notes=[
                f"Settling: from t = 0 until |e| stays within {sim.band:.0%} of the "
                f"{abs(target - h0):g} cm step, measured before the leak opens. Leak recovery: "
                "from the leak's opening until |e| is back in that band (0 if it never left)."
            ],
        )
    )
    table.add("thesis (experiment)", THESIS_SETTLING_TIME, *[None] * 7, thesis=True)
    results = {}
    for source in (STATED, TUNED):
        m = measures(loop.run(source), scenario)
        results[source] = m
        table.add(
            f"smcjax, {source}",
            m["settling_time"],
            m["overshoot"],
            m["ise"],
            m["leak_drop"],
            m["leak_recovery"],
            m["pump_at_max_s"],
            m["steady_state_inflow"],
            m["chattering"],
        )
    section.table(_setpoint_table(loop, scenario, section))
    section.data.update(measures=results, feasibility=feasibility)
    fill = _minimum_fill_time(params, h0, target)
    section.data["minimum_fill_time"] = fill
    section.data["level_filled_in_29_s"] = _level_filled_in(params, h0, THESIS_SETTLING_TIME)
    section.text(*_findings(results, section.data, fill, target, h0, loop))
    plot_signals(
        [loop.run(STATED), loop.run(TUNED)],
        loop.system.plant.state_names,
        ("output", "control"),
        ctx.figure_path("tank_leak.png"),
        labels=["stated gains", "MPSO-tuned gains"],
        title="Conical tank: level and inflow, leak opened mid-run (cf. Figure 5.9)",
        events=[(params.leak_start, "leak opens")],
    )
    section.figure("tank_leak.png", "Level and inflow with the leak (Figure 5.9).")
    return section


def _table_5_1_refusal(scenario) -> str:
    data = scenario.to_dict()
    data["plant"]["params"]["F_in_max"] = TABLE_5_1_INFLOW
    try:
        scenario_from_dict(data)
    except ConfigError as err:
        return str(err)
    return "accepted"


def _minimum_fill_time(params, h0, target) -> float:
    """The fill time at full inflow from h0 to the target, no leak: int A dh / (F - k sqrt h)."""
    h = np.linspace(h0, target, 20001)
    area = math.pi * params.R**2 * h**2 / params.H**2
    return float(np.trapezoid(area / (params.F_in_max - params.discharge * np.sqrt(h)), h))


def _level_filled_in(params, h0, duration) -> float:
    """The level a fill at F_in_max from h0 reaches in ``duration`` (bisection on the fill
    time), capped below the holdable level."""
    low, high = h0, holdable_level(params, params.discharge) * (1.0 - 1e-6)
    for _ in range(60):
        middle = 0.5 * (low + high)
        if _minimum_fill_time(params, h0, middle) < duration:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def _setpoint_table(loop, scenario, section) -> Table:
    """Settling time against the set-point, stated gains: which step gives 29 s?"""
    table = Table(
        "Settling time against the set-point (stated gains, from "
        f"{scenario.simulation.x0[0]:g} cm)",
        ["set-point [cm]", "settling time [s]", "minimum fill time at F_in_max [s]"],
        [],
    )
    params = scenario.plant.parameters()
    sweep = {}
    for target in SETPOINTS:
        run = loop.simulate(
            loop.gains[STATED], system=with_settings(loop.system, reference_value=target)
        )
        scale = abs(target - scenario.simulation.x0[0])
        settle = window_settling_time(run, 0.0, params.leak_start, scenario.simulation.band, scale)
        fill = _minimum_fill_time(params, scenario.simulation.x0[0], target)
        sweep[str(target)] = {"settling_time": settle, "minimum_fill_time": fill}
        table.add(target, settle, fill)
    section.data["setpoint_sweep"] = sweep
    return table


def _findings(results, data, fill, target, h0, loop) -> list:
    stated = results[STATED]
    k = loop.gains[STATED]["k"]
    return [
        "**Why the settling time differs from the experiment's 29 s.**",
        f"- The fill is pump-limited: at F_in_max the level needs {fill:.1f} s to reach "
        f"{target:g} cm, and the law settles in {stated['settling_time']:.1f} s, keeping the "
        f"pump at its maximum for {stated['pump_at_max_s']:.1f} s of it. The settling time is "
        "therefore a property of the step and the pump, not of the gains (the MPSO row is no "
        "faster). The thesis states neither the initial level nor the set-point: at full "
        f"inflow a fill from {h0:g} cm takes 29 s to reach "
        f"{data['level_filled_in_29_s']:.1f} cm, so a step of that size in this model "
        "matches the experiment's settling time (the sweep above).",
        "- The rig adds what the model leaves out: the equal-percentage valve and its "
        "pneumatic lag, the transmitter, a sampled loop (smcjax.bridge models them).",
        f"- The leak is rejected almost at once (max |e| {stated['leak_drop']:.3g} cm): the law "
        f"inverts the model at rate k = {k:g} 1/s, and the pump has the margin to cover the "
        "extra outflow. A sampled implementation needs T_s < 2/k = "
        f"{2.0 / k * 1000:.0f} ms for s_(n+1) = (1 - k T_s) s_n to contract.",
    ]
