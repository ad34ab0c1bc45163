"""Case 3: Van der Pol tracking of y_d = 0.1 sin t, without and with d = 10 sin t
(Figures 3.8-3.9)."""

from ..plot import plot_signals
from .context import STATED, TUNED, Context
from .laws import VAN_DER_POL_PID_SMC, compare_laws, gains_text, objective_text, solver_text
from .report import Section, Table
from .runs import max_abs_error, with_settings

KEY = "van_der_pol"
SCENARIO = "van_der_pol_tracking.toml"
LOOPS = 1  # compared loops registered (robustness revisits them)
STEPS = LOOPS
# The tracking error is measured after the reaching phase, from this time on [s].
TRACKING_FROM = 1.0


def measures(run) -> dict:
    m = {
        k: run.metrics[k]
        for k in (
            "reaching_time",
            "ise",
            "steady_state_error",
            "chattering",
            "effort",
            "max_abs_u",
            "lyapunov_fraction",
        )
    }
    m["tracking_error"] = max_abs_error(run, TRACKING_FROM)
    return m


def run(ctx: Context) -> Section:
    scenario = ctx.scenario(SCENARIO)
    sim = scenario.simulation
    loop = compare_laws(ctx, "Van der Pol tracking", scenario, (VAN_DER_POL_PID_SMC,))["pid_smc"]
    amplitude = scenario.disturbance.fields["amplitude"]
    section = Section(KEY, "Case 3: Van der Pol tracking of y_d = 0.1 sin t (Figures 3.8-3.9)")
    section.text(
        f"Scenario `{scenario.source}`: (2.47) with x0 = (pi/60, 0), y_d = 0.1 sin t, "
        f"|u| <= {scenario.controller.u_limit:g}, {solver_text(sim)}, t1 = {sim.t1:g} s; "
        f"d = 0 (Figure 3.8) and d = {amplitude:g} sin t (Figure 3.9). Objective (tuned with "
        f"d): {objective_text(scenario.tuning)}. The thesis prints no numbers for this "
        "example; its claims are 'a very less convergence time' and complete tracking under "
        "the disturbance.",
    )
    gains = section.table(Table("Gains", ["law", "stated", "origin", "MPSO-tuned"], []))
    gains.add(
        VAN_DER_POL_PID_SMC.label,
        gains_text(loop.gains[STATED]),
        VAN_DER_POL_PID_SMC.origin,
        gains_text(loop.gains[TUNED]),
    )
    table = section.table(
        Table(
            "Van der Pol tracking",
            [
                "gains",
                "d",
                "reaching time |s| <= phi [s]",
                f"max |e| after {TRACKING_FROM:g} s",
                "steady-state |e|",
                "ISE",
                "chattering TV(u)",
                "effort int u^2",
                "max |u|",
            ],
            [],
        )
    )
    results, runs = {}, {}
    undisturbed = with_settings(loop.system, disturbance_amplitude=0.0)
    for source in (STATED, TUNED):
        by_disturbance = {
            "0": loop.simulate(loop.gains[source], system=undisturbed),
            f"{amplitude:g} sin t": loop.run(source),
        }
        for label, run in by_disturbance.items():
            m = measures(run)
            results[f"{source}, d = {label}"] = m
            runs[(source, label)] = run
            table.add(
                f"smcjax, {source}",
                label,
                m["reaching_time"],
                m["tracking_error"],
                m["steady_state_error"],
                m["ise"],
                m["chattering"],
                m["effort"],
                m["max_abs_u"],
            )
    section.data["measures"] = results
    stated = results[f"{STATED}, d = {amplitude:g} sin t"]
    section.text(
        "**Findings.** The thesis's gains reach the boundary layer in "
        f"{stated['reaching_time']:.2f} s and track within {stated['tracking_error']:.2e} after "
        f"{TRACKING_FROM:g} s under d = {amplitude:g} sin t, consistent with Figure 3.9. The "
        f"control saturates at +-{scenario.controller.u_limit:g} at the start (max |u| = "
        f"{stated['max_abs_u']:.3g}); the thesis's Figure 3.9(c) shows no limit, which the "
        "example scenario adds.",
    )
    names = loop.system.plant.state_names
    plot_signals(
        [runs[(STATED, "0")], runs[(STATED, f"{amplitude:g} sin t")], loop.run(TUNED)],
        names,
        ("output", "error", "control"),
        ctx.figure_path("vdp_tracking.png"),
        labels=["stated gains, d = 0", f"stated gains, d = {amplitude:g} sin t", "MPSO, with d"],
        title="Van der Pol tracking y_d = 0.1 sin t (cf. Figures 3.8-3.9)",
    )
    section.figure(
        "vdp_tracking.png", "Van der Pol tracking, error and control (Figures 3.8-3.9)."
    )
    return section
