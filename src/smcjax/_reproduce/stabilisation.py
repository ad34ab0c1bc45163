"""Case 1: pendulum stabilisation with a pulse disturbance, PID vs 1-SMC vs PID-SMC
(equivalent control) vs the proposed PID-SMC (Table 3.1, Figures 3.2-3.4)."""

import math

from ..plot import plot_metric_table, plot_signals
from .context import STATED, TUNED, Context
from .laws import (
    PID,
    PID_SMC,
    PID_SMC_EQ,
    SMC,
    THESIS_TABLE_3_1,
    compare_laws,
    gains_text,
    objective_text,
    solver_text,
)
from .report import Section, Table
from .runs import (
    max_abs_error,
    window_overshoot,
    window_settling_time,
    with_settings,
)

KEY = "stabilisation"
SCENARIO = "pendulum_stabilisation.toml"
LAWS = (PID, SMC, PID_SMC_EQ, PID_SMC)
PULSE_AREAS = (1.0, 10.0, 100.0)
LOOPS = len(LAWS)  # compared loops registered (robustness revisits them)
STEPS = LOOPS

COLUMNS = [
    "law",
    "gains",
    "rise time [s]",
    "settling time [s]",
    "overshoot [rad]",
    "ISE [rad^2 s]",
    "pulse peak |e| [rad]",
    "recovery [s]",
    "chattering TV(u) [N]",
    "effort int u^2 [N^2 s]",
    "max |u| [N]",
]


def measures(run, scenario) -> dict:
    """Table 3.1's numbers of one run: the initial transient is measured before the pulse,
    the disturbance rejection from the pulse on."""
    sim = scenario.simulation
    y0, y_final = sim.x0[0], scenario.reference.fields["value"]
    pulse = scenario.disturbance.fields["start"]
    scale = abs(y_final - y0)
    return {
        "rise_time": run.metrics["rise_time"],
        "settling_time": window_settling_time(run, 0.0, pulse, sim.band, scale),
        "overshoot": window_overshoot(run, 0.0, pulse, y0, y_final),
        "ise": run.metrics["ise"],
        "pulse_peak": max_abs_error(run, pulse),
        "recovery_time": window_settling_time(run, pulse, sim.t1 + sim.dt, sim.band, scale),
        "chattering": run.metrics["chattering"],
        "effort": run.metrics["effort"],
        "max_abs_u": run.metrics["max_abs_u"],
    }


def _row(table, label, gains, m):
    table.add(
        label,
        gains,
        m["rise_time"],
        m["settling_time"],
        m["overshoot"],
        m["ise"],
        m["pulse_peak"],
        m["recovery_time"],
        m["chattering"],
        m["effort"],
        m["max_abs_u"],
    )


def run(ctx: Context) -> Section:
    scenario = ctx.scenario(SCENARIO)
    sim, pulse = scenario.simulation, scenario.disturbance.fields
    u_limit = scenario.controller.u_limit
    loops = compare_laws(ctx, "stabilisation", scenario, LAWS)
    section = Section(KEY, "Case 1: pendulum stabilisation with a pulse disturbance (Table 3.1)")
    section.text(
        f"Scenario `{scenario.source}`: the reduced pendulum (Table 2.1, theta = 0 upright), "
        f"x0 = ({sim.x0[0]:.5f} rad, 0) = 3 degrees from upright, y_d = 0, actuator limit "
        f"|u| <= {u_limit:g} N, {solver_text(sim)}, "
        f"t1 = {sim.t1:g} s. Disturbance: the thesis's d = 1000 delta(10 t) read as a pulse of "
        f"angular acceleration of area {pulse['area']:g} rad/s, width {pulse['width']:g} s, "
        f"from t = {pulse['start']:g} s (see the pulse-size table for the other readings). "
        f"Tuning objective, the same for every law: {objective_text(scenario.tuning)}.",
        "Rise time: 10 % to 90 % of the way from y0 to y_d. Settling time and overshoot: the "
        f"initial transient, before the pulse (band {sim.band:.0%} of |y0|). Pulse peak: "
        "max |e| after the pulse; recovery: from the pulse until |e| stays in the band. "
        "Chattering: total variation of u. The last row of each law repeats its stated gains "
        "without the actuator limit.",
        "Which case Table 3.1 belongs to is not certain: the thesis prints it after the "
        "swing-up figures (3.5-3.7), its columns are the swing-up's laws, and its 1-SMC rise "
        "time, 0.35 s, is also Table 4.1's, a swing-up. It is compared here and with the "
        "swing-up (case 2).",
    )
    section.table(_gains_table(loops))
    table = section.table(Table("Table 3.1, thesis beside smcjax", COLUMNS, []))
    results = {}
    for law in LAWS:
        loop = loops[law.name]
        if law.name in THESIS_TABLE_3_1:
            rise, settle = THESIS_TABLE_3_1[law.name]
            table.add(law.label, "thesis (printed)", rise, settle, *[None] * 7, thesis=True)
        results[law.name] = {}
        for source in (STATED, TUNED):
            m = measures(loop.run(source), scenario)
            results[law.name][source] = m
            _row(table, law.label, f"smcjax, {source}", m)
        unlimited = loop.simulate(
            loop.gains[STATED], system=with_settings(loop.system, u_limit=math.inf)
        )
        results[law.name]["unlimited"] = measures(unlimited, scenario)
        _row(table, law.label, f"smcjax, {STATED}, |u| unlimited", results[law.name]["unlimited"])
    section.data["measures"] = results
    section.table(_pulse_table(ctx, loops, scenario, section))
    section.text(*_differences(loops, results, scenario))
    _figures(ctx, section, loops, scenario)
    return section


def _gains_table(loops) -> Table:
    table = Table(
        "Gains: stated (origin) and MPSO-tuned",
        ["law", "stated gains", "origin", "MPSO-tuned"],
        [],
    )
    for law in LAWS:
        loop = loops[law.name]
        table.add(
            law.label, gains_text(loop.gains[STATED]), law.origin, gains_text(loop.gains[TUNED])
        )
    return table


def _pulse_table(ctx, loops, scenario, section) -> Table:
    """Every law with its stated gains against pulses of area 1, 10 and 100 rad/s."""
    width = scenario.disturbance.fields["width"]
    columns = ["law"]
    for area in PULSE_AREAS:
        columns += [f"A = {area:g}: peak |e| [rad]", f"A = {area:g}: recovery [s]"]
    table = Table(
        f"Pulse size (stated gains, width {width:g} s): the readings of 1000 delta(10 t)",
        columns,
        [],
        notes=[
            "A = 100 rad/s is the literal Dirac reading (delta(10 t) = delta(t)/10); A = 10 "
            "rad/s is a one-sample pulse of height 1000 at the thesis's 0.01 s step. A dash "
            "under recovery: |e| is not back in the band by t1 (the pendulum fell)."
        ],
    )
    sweep = {}
    for law in LAWS:
        loop = loops[law.name]
        cells, sweep[law.name] = [law.label], {}
        for area in PULSE_AREAS:
            run = loop.simulate(
                loop.gains[STATED], system=with_settings(loop.system, disturbance_area=area)
            )
            m = measures(run, scenario)
            sweep[law.name][str(area)] = {k: m[k] for k in ("pulse_peak", "recovery_time")}
            cells += [m["pulse_peak"], m["recovery_time"]]
        table.add(*cells)
    section.data["pulse_sweep"] = sweep
    return table


def _differences(loops, results, scenario) -> list:
    proposed = loops["pid_smc"].gains[STATED]
    smc = loops["smc"].gains[STATED]
    eq = loops["pid_smc_eq"].gains[STATED]
    s0 = eq["Kp"] * abs(scenario.simulation.x0[0])
    bound_proposed = math.log(9.0) / proposed["k"]
    bound_smc = math.log(9.0) / smc["lam"]
    reach_eq = s0 / eq["eps"]
    measured = results["pid_smc"]
    return [
        "**Why the numbers differ from Table 3.1.**",
        f"- *Proposed PID-SMC, 0.02 s.* With an exact model the surface obeys (3.16), "
        f"s' = -k s - ksc |s|^alpha sat(s): s decays at least as fast as e^(-k t), and with "
        f"Kp/Kd = {proposed['Kp'] / proposed['Kd']:.0f} 1/s the error follows s/Kp within a "
        f"few ms. Its 10-90 % time is then ln 9 / k = {bound_proposed:.3f} s for k = "
        f"{proposed['k']:g}, whatever the plant: smcjax measures "
        f"{measured['unlimited']['rise_time']:.3f} s without actuator limit and "
        f"{measured[STATED]['rise_time']:.3f} s at {scenario.controller.u_limit:g} N. "
        f"A 0.02 s rise time needs k of about {math.log(9.0) / 0.02:.0f} 1/s with these "
        "surface gains (the MPSO-tuned row shows what the objective buys), so the printed "
        "gains cannot have produced the printed time.",
        f"- *1-SMC.* Its gains are not printed. Once on s = e' + lam e the error decays as "
        f"e^(-lam t): ln 9 / lam = {bound_smc:.3f} s for smcjax's lam = {smc['lam']:g}; the "
        f"printed 0.35 s corresponds to lam of about {math.log(9.0) / 0.35:.1f} 1/s.",
        f"- *PID-SMC by equivalent control.* With the constant-rate switching term alone, "
        f"s' = -eps sat(s/phi), the surface needs |s(0)|/eps = {s0:.2f}/{eq['eps']:g} = "
        f"{reach_eq:.1f} s to reach the layer: with (3.31)'s unit gain the error hardly moves "
        f"within t1 = {scenario.simulation.t1:g} s (no rise time). The printed 0.1 s needs a "
        "switching gain of the order of |s(0)|/0.1 s; the MPSO-tuned row finds one.",
        "- *Disturbance.* The size of d = 1000 delta(10 t) is not recoverable from the text "
        "(table above): a literal Dirac reading is a 100 rad/s kick that no law holds with a "
        f"{scenario.controller.u_limit:g} N cart; the thesis's figures show the pendulum "
        "recovering, consistent with a much smaller kick or an unlimited actuator.",
    ]


def _figures(ctx, section, loops, scenario):
    names = scenario.plant.plant().state_names
    pulse = scenario.disturbance.fields["start"]
    events = [(pulse, "pulse")]
    labels = [law.label for law in LAWS]
    for source, file, figure in (
        (STATED, "stabilisation_response.png", "3.2"),
        (TUNED, "stabilisation_tuned.png", "3.3"),
    ):
        plot_signals(
            [loops[law.name].run(source) for law in LAWS],
            names,
            ("output", "control"),
            ctx.figure_path(file),
            labels=labels,
            title=f"Pendulum stabilisation, {source} gains (cf. Figure {figure})",
            events=events,
        )
        section.figure(file, f"Stabilisation with the pulse, {source} gains (Figure {figure}).")
    plot_signals(
        [loops[law.name].run(STATED) for law in LAWS],
        names,
        ("output", "error"),
        ctx.figure_path("stabilisation_transient.png"),
        labels=labels,
        title="Pendulum stabilisation: initial transient, stated gains (cf. Figure 3.4)",
        zoom=(0.0, 0.6),
    )
    section.figure(
        "stabilisation_transient.png", "The initial transient, stated gains (Figure 3.4)."
    )
    rows = []
    for law in LAWS[1:]:
        rise, settle = THESIS_TABLE_3_1[law.name]
        m = section.data["measures"][law.name]
        rows.append(
            [law.label, rise, m[STATED]["rise_time"], m[TUNED]["rise_time"], settle]
            + [m[STATED]["settling_time"], m[TUNED]["settling_time"]]
        )
    plot_metric_table(
        ["law", "rise: thesis", "rise: stated", "rise: MPSO", "settle: thesis"]
        + ["settle: stated", "settle: MPSO"],
        rows,
        ctx.figure_path("table_3_1.png"),
        title="Table 3.1 [s]: thesis beside smcjax (stated and MPSO-tuned gains)",
    )
    section.figure("table_3_1.png", "Table 3.1, thesis beside smcjax.")
