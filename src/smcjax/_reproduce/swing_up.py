"""Case 2: pendulum swing-up from hanging against d = 10 sin t, 1-SMC vs PID-SMC (equivalent
control) vs the proposed PID-SMC, on the reduced model and on the full cart-pole
(Figures 3.5-3.7)."""

import math

import numpy as np

from ..plot import plot_signals
from .context import STATED, TUNED, Context
from .laws import (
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
from .runs import singular_crossing, with_settings

KEY = "swing_up"
REDUCED, CART_POLE = "pendulum_swing_up.toml", "cart_pole_swing_up.toml"
LAWS = (SMC, PID_SMC_EQ, PID_SMC)
CART_POLE_LAWS = (SMC, PID_SMC)
LOOPS = len(LAWS) + len(CART_POLE_LAWS)  # compared loops registered
STEPS = LOOPS

COLUMNS = [
    "law",
    "gains",
    "rise time [s]",
    "settling time [s]",
    "overshoot [rad]",
    "ISE [rad^2 s]",
    "steady-state |e| [rad]",
    "chattering TV(u) [N]",
    "max |u| [N]",
    "|G| < g_min steps",
    "u at limit there",
]


def measures(run, system, u_limit) -> dict:
    m = {
        k: run.metrics[k]
        for k in (
            "rise_time",
            "settling_time",
            "overshoot",
            "ise",
            "steady_state_error",
            "chattering",
            "effort",
            "max_abs_u",
            "lyapunov_fraction",
        )
    }
    m["singularity"] = singular_crossing(run, system, u_limit)
    return m


def _row(table, label, source, m, extra=()):
    table.add(
        label,
        source,
        m["rise_time"],
        m["settling_time"],
        m["overshoot"],
        m["ise"],
        m["steady_state_error"],
        m["chattering"],
        m["max_abs_u"],
        m["singularity"]["near_singular_steps"],
        m["singularity"]["u_at_limit"],
        *extra,
    )


def run(ctx: Context) -> Section:
    reduced = ctx.scenario(REDUCED)
    cart = ctx.scenario(CART_POLE)
    sim = reduced.simulation
    u_limit = reduced.controller.u_limit
    loops = compare_laws(ctx, "swing-up (reduced)", reduced, LAWS)
    cart_loops = compare_laws(ctx, "swing-up (cart-pole)", cart, CART_POLE_LAWS, tuned_on=loops)
    section = Section(KEY, "Case 2: swing-up from hanging against d = 10 sin t (Figures 3.5-3.7)")
    section.text(
        f"Scenarios `{reduced.source}` (reduced pendulum) and `{cart.source}` (full cart-pole, "
        f"the stand-in for the SimMechanics model): x0 = hanging (theta = pi), y_d = 0, "
        f"d = {reduced.disturbance.fields['amplitude']:g} sin t, |u| <= {u_limit:g} N, "
        f"{solver_text(sim)}, t1 = {sim.t1:g} s. Objective: {objective_text(reduced.tuning)}. "
        "The MPSO gains are tuned on the reduced model and reused on the cart-pole. The "
        "thesis's claims (Figures 3.5-3.7) are that PID-SMC converges faster than SMC and "
        "holds the error near zero, inside the boundary layer. Table 3.1 follows these "
        "figures in the thesis, its columns are this case's laws and its 1-SMC rise time "
        "(0.35 s) is Table 4.1's swing-up value, so it is compared here as well as in case 1.",
        "'|G| < g_min steps' counts the 1 ms grid points where the input gain G(theta) = "
        "-m l cos(theta)/D is below g_min (the law divides by a regularised G there, i.e. "
        "within about 1.5 degrees of horizontal); 'u at limit there' says whether the "
        "actuator was saturated at those points.",
    )
    gains = section.table(
        Table("Gains (tuned on the reduced model)", ["law", "stated", "origin", "MPSO-tuned"], [])
    )
    for law in LAWS:
        g = loops[law.name].gains
        gains.add(law.label, gains_text(g[STATED]), law.origin, gains_text(g[TUNED]))

    table = section.table(Table("Swing-up on the reduced model", COLUMNS, []))
    results = {"reduced": {}, "cart_pole": {}}
    for law in LAWS:
        loop = loops[law.name]
        results["reduced"][law.name] = {}
        for source in (STATED, TUNED):
            m = measures(loop.run(source), loop.system, u_limit)
            results["reduced"][law.name][source] = m
            _row(table, law.label, f"smcjax, {source}", m)
        unlimited = loop.simulate(
            loop.gains[STATED], system=with_settings(loop.system, u_limit=math.inf)
        )
        m = measures(unlimited, loop.system, math.inf)
        results["reduced"][law.name]["unlimited"] = m
        _row(table, law.label, f"smcjax, {STATED}, |u| unlimited", m)

    section.table(_table_3_1(results["reduced"], sim.band))

    cart_table = section.table(
        Table(
            "Swing-up on the full cart-pole",
            [*COLUMNS, "max |x| cart [m]", "max |theta - theta_reduced| [rad]"],
            [],
        )
    )
    for law in CART_POLE_LAWS:
        results["cart_pole"][law.name] = {}
        for source in (STATED, TUNED):
            run_cart = cart_loops[law.name].run(source)
            m = measures(run_cart, cart_loops[law.name].system, u_limit)
            m["max_abs_x"] = float(np.nanmax(np.abs(run_cart.state("x"))))
            m["theta_difference"] = float(
                np.nanmax(np.abs(run_cart.state("theta") - loops[law.name].run(source).output))
            )
            results["cart_pole"][law.name][source] = m
            _row(
                cart_table,
                law.label,
                f"smcjax, {source}",
                m,
                (m["max_abs_x"], m["theta_difference"]),
            )
    section.data["measures"] = results
    section.text(*_findings(results, u_limit))
    _figures(ctx, section, loops, cart_loops, reduced)
    return section


def _table_3_1(reduced, band) -> Table:
    """Table 3.1's rise and settling times beside this swing-up's (reduced model)."""
    table = Table(
        "Table 3.1, thesis beside the swing-up (reduced model)",
        ["law", "gains", "rise time [s]", "settling time [s]"],
        [],
        notes=[
            "Rise time: 10 % to 90 % of the way from hanging to upright; settling time: "
            f"from when |e| stays within {band:.0%} of pi."
        ],
    )
    for law in LAWS:
        rise, settle = THESIS_TABLE_3_1[law.name]
        table.add(law.label, "thesis (printed)", rise, settle, thesis=True)
        for source, label in (
            (STATED, f"smcjax, {STATED}"),
            (TUNED, f"smcjax, {TUNED}"),
            ("unlimited", f"smcjax, {STATED}, |u| unlimited"),
        ):
            m = reduced[law.name][source]
            table.add(law.label, label, m["rise_time"], m["settling_time"])
    return table


def _findings(results, u_limit) -> list:
    red = results["reduced"]
    smc, pid_smc = red["smc"][STATED], red["pid_smc"][STATED]
    free_smc, free_pid = red["smc"]["unlimited"], red["pid_smc"]["unlimited"]
    cart = results["cart_pole"]["pid_smc"][STATED]
    equivalent = red["pid_smc_eq"][STATED]
    return [
        "**Findings.**",
        f"- With |u| <= {u_limit:g} N the swing-up time is set by the actuator: both laws "
        f"push at the limit for most of the swing (rise time {smc['rise_time']:.3f} s for "
        f"1-SMC, {pid_smc['rise_time']:.3f} s for PID-SMC). Without the limit the laws set it "
        f"({free_smc['rise_time']:.3f} s and {free_pid['rise_time']:.3f} s), at peak forces of "
        f"{free_smc['max_abs_u']:.3g} N and {free_pid['max_abs_u']:.3g} N.",
        f"- The integral term removes the steady-state error that d = 10 sin t leaves with "
        f"1-SMC: mean |e| over the last 10 % of the run {smc['steady_state_error']:.2e} rad "
        f"(1-SMC) against {pid_smc['steady_state_error']:.2e} rad (PID-SMC), the thesis's "
        "Figure 3.7 claim.",
        f"- PID-SMC by equivalent control with (3.31)'s unit switching gain does not swing "
        f"up (mean |e| over the last 10 % of the run {equivalent['steady_state_error']:.2f} "
        f"rad): its constant-rate term eps = {PID_SMC_EQ.gains['eps']:g} cannot move the "
        f"surface from |s(0)| = Kp pi = {PID_SMC_EQ.gains['Kp'] * math.pi:.0f} within the "
        "run; with the MPSO-tuned switching gain it "
        + ("does" if red["pid_smc_eq"][TUNED]["steady_state_error"] < 0.1 else "does not either")
        + " (table).",
        f"- *Table 3.1 against the swing-up* (table above). With the limit the rise times "
        f"({smc['rise_time']:.2f} s 1-SMC, {pid_smc['rise_time']:.2f} s PID-SMC) are the "
        "actuator's, not the laws'; without it 1-SMC rises / settles in "
        f"{free_smc['rise_time']:.3f} / {free_smc['settling_time']:.3f} s (printed 0.35 / "
        f"0.55 s) and PID-SMC in {free_pid['rise_time']:.3f} / "
        f"{free_pid['settling_time']:.3f} s (printed 0.02 / 0.02 s). The printed ordering, "
        "PID-SMC faster than 1-SMC, "
        + ("holds" if free_pid["rise_time"] < free_smc["rise_time"] else "does not hold")
        + " without the limit.",
        f"- Every swing-up crosses G = 0 at theta = pi/2 (min |G| = "
        f"{pid_smc['singularity']['min_abs_g']:.2g}, {pid_smc['singularity']['crossings']} "
        "sign change of G for PID-SMC): the laws stay finite only because smcjax regularises "
        "G.",
        f"- On the cart-pole the angle follows the reduced model to "
        f"{cart['theta_difference']:.1e} rad (the reduced model is exact for b = 0), while "
        f"the cart travels up to {cart['max_abs_x']:.3g} m: the model has no track, a real rig "
        "would need a position loop or a longer track than this.",
    ]


def _figures(ctx, section, loops, cart_loops, scenario):
    names = scenario.plant.plant().state_names
    stated = {name: loop.run(STATED) for name, loop in loops.items()}
    plot_signals(
        [stated["smc"], stated["pid_smc"]],
        names,
        ("output", "error", "control"),
        ctx.figure_path("swing_up_response.png"),
        labels=[SMC.label, PID_SMC.label],
        title="Swing-up against d = 10 sin t, stated gains (cf. Figure 3.5)",
    )
    section.figure("swing_up_response.png", "1-SMC vs PID-SMC swing-up (Figure 3.5).")
    plot_signals(
        [stated["pid_smc"], stated["pid_smc_eq"], loops["pid_smc_eq"].run(TUNED)],
        names,
        ("output", "control"),
        ctx.figure_path("swing_up_equivalent.png"),
        labels=[PID_SMC.label, f"{PID_SMC_EQ.label}, stated", f"{PID_SMC_EQ.label}, MPSO"],
        title="Proposed PID-SMC vs equivalent control (cf. Figure 3.6)",
    )
    section.figure("swing_up_equivalent.png", "PID-SMC vs equivalent control (Figure 3.6).")
    plot_signals(
        [stated["pid_smc"], loops["pid_smc"].run(TUNED)],
        names,
        ("error", "surface"),
        ctx.figure_path("swing_up_error.png"),
        labels=[f"{PID_SMC.label}, stated", f"{PID_SMC.label}, MPSO"],
        title="PID-SMC error and sliding variable after the swing (cf. Figure 3.7)",
        zoom=(1.0, scenario.simulation.t1),
    )
    section.figure("swing_up_error.png", "PID-SMC error after the swing-up (Figure 3.7).")
    cart_names = cart_loops["pid_smc"].system.plant.state_names
    plot_signals(
        [cart_loops[law.name].run(source) for law in CART_POLE_LAWS for source in (STATED, TUNED)],
        cart_names,
        ("output", "x", "control"),
        ctx.figure_path("cart_pole_swing_up.png"),
        labels=[f"{law.label}, {source}" for law in CART_POLE_LAWS for source in (STATED, TUNED)],
        title="Swing-up on the full cart-pole: angle, cart position, force",
    )
    section.figure("cart_pole_swing_up.png", "Swing-up on the full cart-pole.")
