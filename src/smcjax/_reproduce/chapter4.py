"""Case 4: chapter 4, 1-SMC vs PI-2SMC vs PI-2SMC + PD-SMC, swing-up and tracking
(Table 4.1 with the singularity row measured, Figures 4.2-4.5)."""

import math

import numpy as np

from ..plot import plot_metric_table, plot_signals
from .context import STATED, TUNED, Context
from .laws import PI_2SMC, PI_2SMC_PD, SMC, compare_laws, gains_text, objective_text, solver_text
from .report import Section, Table
from .runs import max_abs_error, singular_crossing, window_settling_time, with_settings

KEY = "chapter4"
SWING_UP, TRACKING = "chapter4_swing_up.toml", "chapter4_tracking.toml"
LAWS = (SMC, PI_2SMC, PI_2SMC_PD)
LOOPS = 2 * len(LAWS)  # compared loops registered (robustness revisits them)
STEPS = LOOPS
# Table 4.1: rise time [s], peak overshoot [rad], settling time [s], singularity.
THESIS_TABLE_4_1 = {
    "smc": (0.35, 0.0, 0.47, True),
    "pi_2smc": (0.05, 0.43, 0.07, True),
    "pi_2smc_pd": (0.05, 0.0, 0.07, False),
}
BLENDS = (0.0, 0.25, 0.5, 0.75, 1.0)
# The tracking error is measured after the swing-up, from this time on [s].
TRACKING_FROM = 1.5
# Settling bands (fractions of the manoeuvre pi) beside the scenario's 2 %: the 2 % band is
# 0.063 rad wide, loose enough to hide the slow tail of the PI surface.
TIGHT_BANDS = (0.005, 0.001)
# |e| is also reported at these times [s].
ERROR_TIMES = (1.0, 2.0)

TABLE_COLUMNS = [
    "law",
    "gains",
    "rise time [s]",
    "overshoot [rad]",
    "settling time [s]",
    "singularity: crosses G = 0",
    "|G| < g_min steps",
    "min |G| [rad/(s^2 N)]",
    "u at limit there",
    "max |u| [N]",
]


def swing_up_measures(run, system, u_limit) -> dict:
    crossing = singular_crossing(run, system, u_limit)
    return {
        "rise_time": run.metrics["rise_time"],
        "overshoot": run.metrics["overshoot"],
        "settling_time": run.metrics["settling_time"],
        "singular": crossing["crossings"] > 0 or crossing["near_singular_steps"] > 0,
        "singularity": crossing,
        "ise": run.metrics["ise"],
        "chattering": run.metrics["chattering"],
        "max_abs_u": run.metrics["max_abs_u"],
        "lyapunov_fraction": run.metrics["lyapunov_fraction"],
    }


def _table_row(table, label, source, m):
    c = m["singularity"]
    table.add(
        label,
        source,
        m["rise_time"],
        m["overshoot"],
        m["settling_time"],
        m["singular"],
        c["near_singular_steps"],
        c["min_abs_g"],
        c["u_at_limit"],
        m["max_abs_u"],
    )


def run(ctx: Context) -> Section:
    swing = ctx.scenario(SWING_UP)
    track = ctx.scenario(TRACKING)
    u_limit = swing.controller.u_limit
    swing_loops = compare_laws(ctx, "chapter 4 swing-up", swing, LAWS)
    track_loops = compare_laws(ctx, "chapter 4 tracking", track, LAWS)
    section = Section(KEY, "Case 4: chapter 4, PI-2SMC and PI-2SMC + PD-SMC (Table 4.1)")
    sim = swing.simulation
    section.text(
        f"Scenarios `{swing.source}` (swing-up, y_d = 0) and `{track.source}` (tracking, "
        f"x_d = 0.1 sin t), both from x0 = [pi, 0] on the reduced pendulum, d = "
        f"{swing.disturbance.fields['amplitude']:g} sin t (the external 10 sin t plus the 0.5 "
        f"sin t model uncertainty), |u| <= {u_limit:g} N, {solver_text(sim)}, t1 = "
        f"{sim.t1:g} s (swing-up) and {track.simulation.t1:g} s (tracking). Objective: "
        f"{objective_text(swing.tuning)}. PI-2SMC + PD-SMC is smcjax's reading of the "
        "structure the thesis describes in words: the applied demand on theta'' is "
        "(1 - blend) x PI-2SMC's + blend x the PD-SMC's, blend = "
        f"{PI_2SMC_PD.settings['blend']:g} (docs/derivations.md).",
        "**What 'singularity' means here.** The laws divide by the input gain G(theta) = "
        "-m l cos(theta)/D, which is zero at theta = +-pi/2; every swing-up from hanging "
        "passes there. Measured: 'crosses G = 0' (G changes sign along the trajectory, or a "
        "grid point has |G| < g_min), the number of 1 ms grid points with |G| < g_min = "
        f"{float(swing_loops['smc'].system.model.g_min):g}, the smallest |G| met, and "
        "whether u was at its limit at those points (the law demanding more than the actuator "
        "gives). The thesis's 'yes/no' is what its SimMechanics runs showed; a 'no' cannot "
        "mean that the trajectory avoided theta = pi/2.",
    )
    gains = section.table(
        Table("Gains", ["law", "stated", "origin", "MPSO (swing-up)", "MPSO (tracking)"], [])
    )
    for law in LAWS:
        gains.add(
            law.label,
            gains_text(swing_loops[law.name].gains[STATED]),
            law.origin,
            gains_text(swing_loops[law.name].gains[TUNED]),
            gains_text(track_loops[law.name].gains[TUNED]),
        )
    table = section.table(Table("Table 4.1 (swing-up), thesis beside smcjax", TABLE_COLUMNS, []))
    results = {"swing_up": {}, "tracking": {}}
    for law in LAWS:
        loop = swing_loops[law.name]
        rise, overshoot, settle, singular = THESIS_TABLE_4_1[law.name]
        table.add(
            law.label,
            "thesis (printed)",
            rise,
            overshoot,
            settle,
            singular,
            *[None] * 4,
            thesis=True,
        )
        results["swing_up"][law.name] = {}
        for source in (STATED, TUNED):
            m = swing_up_measures(loop.run(source), loop.system, u_limit)
            results["swing_up"][law.name][source] = m
            _table_row(table, law.label, f"smcjax, {source}", m)
        unlimited = loop.simulate(
            loop.gains[STATED], system=with_settings(loop.system, u_limit=math.inf)
        )
        m = swing_up_measures(unlimited, loop.system, math.inf)
        m.update(_tail(unlimited, sim))
        results["swing_up"][law.name]["unlimited"] = m
        _table_row(table, law.label, f"smcjax, {STATED}, |u| unlimited", m)
    section.table(_tail_table(results["swing_up"], sim))
    section.text(_slow_root_text(swing_loops["pi_2smc"].gains[STATED]))
    section.table(_tracking_table(track_loops, results))
    section.table(_blend_table(swing_loops["pi_2smc_pd"], u_limit, section))
    section.data["measures"] = results
    section.text(*_findings(results, section.data["blend_sweep"]))
    _figures(ctx, section, swing_loops, track_loops, results)
    return section


def _tail(run, sim) -> dict:
    """Settling in tighter bands and |e| at ERROR_TIMES: how the swing-up ends."""
    out = {
        f"settling_time_{band:g}": window_settling_time(run, 0.0, sim.t1 + sim.dt, band, math.pi)
        for band in TIGHT_BANDS
    }
    for t in ERROR_TIMES:
        out[f"abs_e_at_{t:g}"] = float(np.abs(run.e[np.searchsorted(run.ts, t - 1e-12)]))
    return out


def slow_roots(gains) -> tuple:
    """The roots of the linear part of (4.12), r^2 + k1 r + k2 = 0, slow one first [1/s]."""
    roots = np.roots([1.0, gains["k1"], gains["k2"]])
    return tuple(sorted(roots, key=lambda r: abs(r.real)))


def _slow_root_text(gains) -> str:
    slow, fast = slow_roots(gains)
    return (
        f"**The slow tail.** The linear part of (4.12), s'' + k1 s' + k2 s, has the roots "
        f"{slow.real:.3g} and {fast.real:.4g} 1/s for k1 = {gains['k1']:g}, k2 = "
        f"{gains['k2']:g}: once PI-2SMC's switching terms are small, s, and with it e, decays "
        f"as e^({slow.real:.2f} t), a time constant of {-1.0 / slow.real:.2g} s (the blend "
        "keeps this tail through its PI-2SMC half; 1-SMC's tail is the residue of d). The "
        "table above "
        f"gives the settling times in tighter bands than the scenario's and |e| at "
        f"{' and '.join(f'{t:g} s' for t in ERROR_TIMES)}, without the force limit."
    )


def _tail_table(swing, sim) -> Table:
    columns = ["law", f"settling, {sim.band:.0%} band [s]"]
    columns += [f"settling, {band:.1%} band [s]" for band in TIGHT_BANDS]
    columns += [f"|e| at {t:g} s [rad]" for t in ERROR_TIMES]
    table = Table(
        "How the swing-up ends (stated gains, |u| unlimited): settling in tighter bands",
        columns,
        [],
        notes=[
            f"Bands are fractions of pi: {sim.band:.0%} = {sim.band * math.pi:.3f} rad, "
            + ", ".join(f"{band:.1%} = {band * math.pi:.4f} rad" for band in TIGHT_BANDS)
            + f". A dash: not settled by t1 = {sim.t1:g} s."
        ],
    )
    for law in LAWS:
        m = swing[law.name]["unlimited"]
        table.add(
            law.label,
            m["settling_time"],
            *[m[f"settling_time_{band:g}"] for band in TIGHT_BANDS],
            *[m[f"abs_e_at_{t:g}"] for t in ERROR_TIMES],
        )
    return table


def _tracking_table(loops, results) -> Table:
    table = Table(
        "Tracking x_d = 0.1 sin t from hanging",
        [
            "law",
            "gains",
            "ISE [rad^2 s]",
            f"max |e| after {TRACKING_FROM:g} s [rad]",
            "steady-state |e| [rad]",
            "chattering TV(u) [N]",
            "max |u| [N]",
            "singularity: crosses G = 0",
            "u at limit there",
        ],
        [],
        notes=[
            "The thesis prints no numbers for tracking (Figures 4.3-4.5 only). The swing-up "
            "makes almost all of the ISE, so the MPSO gains, which minimise ISE plus "
            "chattering, need not track better after it than the stated ones."
        ],
    )
    for law in LAWS:
        loop = loops[law.name]
        results["tracking"][law.name] = {}
        for source in (STATED, TUNED):
            run = loop.run(source)
            crossing = singular_crossing(run, loop.system, loop.scenario.controller.u_limit)
            m = {
                "ise": run.metrics["ise"],
                "tracking_error": max_abs_error(run, TRACKING_FROM),
                "steady_state_error": run.metrics["steady_state_error"],
                "chattering": run.metrics["chattering"],
                "max_abs_u": run.metrics["max_abs_u"],
                "singular": crossing["crossings"] > 0 or crossing["near_singular_steps"] > 0,
                "singularity": crossing,
                "lyapunov_fraction": run.metrics["lyapunov_fraction"],
            }
            results["tracking"][law.name][source] = m
            table.add(
                law.label,
                f"smcjax, {source}",
                m["ise"],
                m["tracking_error"],
                m["steady_state_error"],
                m["chattering"],
                m["max_abs_u"],
                m["singular"],
                crossing["u_at_limit"],
            )
    return table


def _blend_table(loop, u_limit, section) -> Table:
    """PI-2SMC + PD-SMC with its stated gains for blends from 0 (PI-2SMC) to 1 (PD-SMC)."""
    table = Table(
        "The PD-SMC blend (stated gains, swing-up): 0 = PI-2SMC alone, 1 = PD-SMC alone",
        ["blend", "rise time [s]", "overshoot [rad]", "settling time [s]", "|G| < g_min steps"]
        + ["u at limit there"],
        [],
    )
    sweep = {}
    for blend in BLENDS:
        run = loop.simulate(
            loop.gains[STATED], system=with_settings(loop.system, controller_blend=blend)
        )
        m = swing_up_measures(run, loop.system, u_limit)
        sweep[str(blend)] = m
        table.add(
            blend,
            m["rise_time"],
            m["overshoot"],
            m["settling_time"],
            m["singularity"]["near_singular_steps"],
            m["singularity"]["u_at_limit"],
        )
    section.data["blend_sweep"] = sweep
    return table


def _findings(results, sweep) -> list:
    swing = results["swing_up"]
    free = {name: swing[name]["unlimited"] for name in swing}
    limited = {name: swing[name][STATED] for name in swing}
    overshoots = [sweep[key]["overshoot"] for key in sweep]
    return [
        "**Why the numbers differ from Table 4.1.**",
        f"- *Times.* Without an actuator limit the printed gains give rise / settling times "
        f"of {free['pi_2smc']['rise_time']:.3f} / {free['pi_2smc']['settling_time']:.3f} s "
        f"(PI-2SMC) and {free['pi_2smc_pd']['rise_time']:.3f} / "
        f"{free['pi_2smc_pd']['settling_time']:.3f} s (PI-2SMC + PD-SMC), close to the "
        f"printed 0.05 / 0.07 s, at peak forces of {free['pi_2smc']['max_abs_u']:.3g} N and "
        f"{free['pi_2smc_pd']['max_abs_u']:.3g} N. Those settling times are in the 2 % band "
        f"of pi, 0.063 rad: the error is then still {free['pi_2smc']['abs_e_at_1']:.2g} rad "
        f"(PI-2SMC) and {free['pi_2smc_pd']['abs_e_at_1']:.2g} rad (PI-2SMC + PD-SMC) at "
        f"1 s and {free['pi_2smc']['abs_e_at_2']:.2g} / "
        f"{free['pi_2smc_pd']['abs_e_at_2']:.2g} rad at 2 s, decaying with the slow root "
        "above, so 'settled at 0.07 s' holds only for the loose band (the tighter bands are "
        "in the table above). A physical limit of the order of 20 N "
        f"makes every swing-up take about {limited['pi_2smc']['rise_time']:.2f} s. The "
        "printed times therefore point to a simulation without a force limit.",
        f"- *Overshoot.* Without the limit PI-2SMC overshoots by "
        f"{free['pi_2smc']['overshoot']:.3f} rad and PI-2SMC + PD-SMC by "
        f"{free['pi_2smc_pd']['overshoot']:.3f} rad (printed 0.43 and 0). Over the blend "
        f"sweep the overshoot goes from {overshoots[0]:.3f} rad (PI-2SMC alone) to "
        f"{overshoots[-1]:.3f} rad (PD-SMC alone): the PD feedback does damp the PI-2SMC "
        "overshoot, the direction the thesis reports.",
        "- *Singularity.* Every law crosses G = 0 on the way up (the measured rows): the "
        "blend divides by the same G, so the PD-SMC term cannot remove the singularity. What "
        "it can change is how hard the law pushes there; the 'u at limit' column shows it. "
        "The thesis's 'No' is not reproduced: it is not a property of the law.",
    ]


def _figures(ctx, section, swing_loops, track_loops, results):
    names = swing_loops["smc"].system.plant.state_names
    labels = [law.label for law in LAWS]
    plot_signals(
        [swing_loops[law.name].run(STATED) for law in LAWS],
        names,
        ("output", "control"),
        ctx.figure_path("ch4_swing_up.png"),
        labels=labels,
        title="Chapter 4 swing-up, stated gains (cf. Figure 4.2)",
        zoom=(0.0, 2.0),
    )
    section.figure("ch4_swing_up.png", "Swing-up of the three laws (Figure 4.2).")
    tracking_runs = [track_loops[law.name].run(STATED) for law in LAWS]
    plot_signals(
        tracking_runs,
        names,
        ("output",),
        ctx.figure_path("ch4_tracking_transient.png"),
        labels=labels,
        title="Tracking x_d = 0.1 sin t from hanging: transient (cf. Figure 4.3)",
        zoom=(0.0, 2.0),
    )
    section.figure("ch4_tracking_transient.png", "Tracking transient (Figure 4.3).")
    plot_signals(
        tracking_runs,
        names,
        ("output", "control"),
        ctx.figure_path("ch4_tracking.png"),
        labels=labels,
        title="Tracking x_d = 0.1 sin t after the swing-up (cf. Figure 4.4)",
        zoom=(TRACKING_FROM, track_loops["smc"].config.t1),
    )
    section.figure("ch4_tracking.png", "Tracking after the swing-up (Figure 4.4).")
    plot_signals(
        tracking_runs,
        names,
        ("error",),
        ctx.figure_path("ch4_error.png"),
        labels=labels,
        title="Tracking error (cf. Figure 4.5)",
        zoom=(TRACKING_FROM, track_loops["smc"].config.t1),
    )
    section.figure("ch4_error.png", "Tracking error (Figure 4.5).")
    crossing = _crossing_time(swing_loops["pi_2smc"].run(STATED))
    plot_signals(
        [swing_loops[law.name].run(STATED) for law in LAWS],
        names,
        ("output", "control"),
        ctx.figure_path("ch4_singularity.png"),
        labels=labels,
        title="Through theta = pi/2, where G = 0 (stated gains)",
        zoom=(crossing - 0.15, crossing + 0.15),
        events=[(crossing, "PI-2SMC at pi/2")],
    )
    section.figure("ch4_singularity.png", "Angle and force around the crossing of theta = pi/2.")
    rows = []
    for law in LAWS:
        rise, overshoot, settle, singular = THESIS_TABLE_4_1[law.name]
        m = results["swing_up"][law.name]
        rows.append(["thesis", law.label, rise, overshoot, settle, singular])
        for source in (STATED, TUNED, "unlimited"):
            r = m[source]
            rows.append(
                [source, law.label, r["rise_time"], r["overshoot"], r["settling_time"]]
                + [r["singular"]]
            )
    plot_metric_table(
        ["gains", "law", "rise [s]", "overshoot [rad]", "settling [s]", "singularity"],
        rows,
        ctx.figure_path("table_4_1.png"),
        title="Table 4.1: thesis beside smcjax (stated, MPSO, stated without the force limit)",
    )
    section.figure("table_4_1.png", "Table 4.1, thesis beside smcjax.")


def _crossing_time(run) -> float:
    """The first time |theta| falls below pi/2 (NaN never happens on a swing-up run)."""
    below = np.flatnonzero(np.abs(run.output) < math.pi / 2)
    return float(run.ts[below[0]]) if below.size else float(run.ts[-1] / 2)
