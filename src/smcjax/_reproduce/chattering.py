"""Case 8: chattering of the switching functions sign, sat and tanh against the second-order
law, on the pendulum held upright against d = 10 sin t; beside them, marked as beyond the
thesis, super-twisting, nonsingular (fast) terminal, adaptive, fixed- and predefined-time,
integral and discrete-time SMC, the sign's implicit discretisation and the higher-order
sliding modes twisting, quasi-continuous 2-SMC and quasi-continuous HOSM
(docs/derivations.md)."""

import math

import numpy as np

from ..plot import plot_signals
from .context import Context
from .laws import (
    ADAPTIVE_SMC,
    ADAPTIVE_SUPER_TWISTING,
    DISCRETE_SMC,
    FAST_TERMINAL,
    FIXED_TIME,
    HOSM,
    INTEGRAL_SMC,
    PI_2SMC,
    PID_SMC,
    PREDEFINED_TIME,
    QUASI_CONTINUOUS,
    SUPER_TWISTING,
    TERMINAL,
    TWISTING,
    gains_text,
    solver_text,
)
from .report import Section, Table
from .runs import Batch, closed_loop, variant, with_settings

KEY = "chattering"
SCENARIO = "pendulum_swing_up.toml"
SECOND_ORDER_SCENARIO = "chapter4_swing_up.toml"
SWITCHING = ("sign", "sat", "tanh")
# The laws beyond the thesis, each with the switching function it is meant with: the exact
# super-twisting algorithm (sign acts on v', u stays continuous), the terminal law with sat,
# the adaptive, convergence-time, integral and discrete laws, and the higher-order sliding
# modes on the angle error, each the exact law (the quasi-continuous ones have no switching
# function).
FAMILIES = (
    (ADAPTIVE_SMC, "sign"),
    (ADAPTIVE_SUPER_TWISTING, "sign"),
    (FIXED_TIME, "sign"),
    (PREDEFINED_TIME, "sign"),
    (FAST_TERMINAL, "sat"),
    (INTEGRAL_SMC, "sat"),
    (DISCRETE_SMC, "sign"),
)
HIGHER_ORDER = ((TWISTING, "sign"), (QUASI_CONTINUOUS, None), (HOSM, None))
BEYOND_THESIS = ((SUPER_TWISTING, "sign"), (TERMINAL, "sat"), *FAMILIES, *HIGHER_ORDER)
# And the constant-rate PID-SMC with sign, its switching term discretised implicitly.
IMPLICIT = "implicit"
STEPS = len(SWITCHING) + 1 + len(BEYOND_THESIS) + 1
# Three degrees from upright: the stabilisation start of case 1.
X0 = (math.pi / 60, 0.0)
ZOOM = (2.0, 2.1)
# A constant-rate switching term, ksc sw(s) (alpha = 0), larger than Kd |d| = 8: the laws
# then slide on s = 0, where the switching function decides the chattering.
SWITCHING_GAIN = 30.0
# The sliding phase, after the initial transient [s].
SLIDING_FROM = 1.0


def sliding_chattering(run) -> float:
    """Total variation of u in the sliding phase, t >= SLIDING_FROM."""
    u = run.u[run.ts >= SLIDING_FROM - 1e-12]
    return float(np.sum(np.abs(np.diff(u))))


def largest_step(run) -> float:
    """max |u_n - u_(n-1)| in the sliding phase: a continuous control moves by O(T) per
    sample, a switching one by up to the width of its discontinuity."""
    u = run.u[run.ts >= SLIDING_FROM - 1e-12]
    return float(np.max(np.abs(np.diff(u))))


def run(ctx: Context) -> Section:
    base = ctx.scenario(SCENARIO)
    amplitude = base.disturbance.fields["amplitude"]
    alpha, ksc = base.controller.alpha, PID_SMC.gains["ksc"]
    runs = {}
    for switching in SWITCHING:
        scenario = variant(base, PID_SMC.controller(switching=switching), PID_SMC.bounds)
        batch = Batch(scenario, *closed_loop(scenario), ctx.settings.particles)
        constant_rate = with_settings(batch.system, controller_alpha=0.0)
        gains = {**PID_SMC.gains, "ksc": SWITCHING_GAIN}
        runs[f"PID-SMC, {switching}, thesis (alpha = {alpha:g}, ksc = {ksc:g})"] = batch.run(
            PID_SMC.gains, x0=X0
        )
        runs[f"PID-SMC, {switching}, alpha = 0, ksc = {SWITCHING_GAIN:g}"] = batch.run(
            gains, constant_rate, x0=X0
        )
        ctx.progress.advance(f"chattering: {switching}")
    second = ctx.scenario(SECOND_ORDER_SCENARIO)
    scenario = variant(second, PI_2SMC.controller(), PI_2SMC.bounds)
    batch = Batch(scenario, *closed_loop(scenario), ctx.settings.particles)
    system = with_settings(batch.system, disturbance_amplitude=amplitude)
    runs[f"{PI_2SMC.label} (second order), sat"] = batch.run(PI_2SMC.gains, system, x0=X0)
    ctx.progress.advance("chattering: second-order law")
    beyond = []
    for law, switching in BEYOND_THESIS:
        # None: a law without a switching function (its scenario default is left as it is).
        settings = {} if switching is None else {"switching": switching}
        scenario = variant(base, law.controller(**settings), law.bounds)
        batch = Batch(scenario, *closed_loop(scenario), ctx.settings.particles)
        label = law.label if switching is None else f"{law.label}, {switching}"
        runs[label] = batch.run(law.gains, x0=X0)
        beyond.append(label)
        ctx.progress.advance(f"chattering: {law.name}")
    implicit = PID_SMC.controller(switching="sign", alpha=0.0, discretisation=IMPLICIT)
    scenario = variant(base, implicit, PID_SMC.bounds)
    batch = Batch(scenario, *closed_loop(scenario), ctx.settings.particles)
    implicit_label = (
        f"PID-SMC, sign, alpha = 0, ksc = {SWITCHING_GAIN:g}, implicit (beyond the thesis)"
    )
    runs[implicit_label] = batch.run({**PID_SMC.gains, "ksc": SWITCHING_GAIN}, x0=X0)
    beyond.append(implicit_label)
    ctx.progress.advance("chattering: implicit discretisation")

    section = Section(KEY, "Case 8: chattering, sign vs sat vs tanh vs the second-order law")
    section.text(
        f"Scenario `{base.source}` (and `{second.source}` for the second-order law), the "
        f"pendulum held upright from 3 degrees against d = {amplitude:g} sin t, |u| <= "
        f"{base.controller.u_limit:g} N, {solver_text(base.simulation)}, t1 = "
        f"{base.simulation.t1:g} s: the proposed PID-SMC with the thesis's chapter-3 gains "
        f"and the switching function sign, sat or tanh (phi = {base.controller.boundary:g}); "
        f"the same law with a constant-rate switching term, alpha = 0 and ksc = "
        f"{SWITCHING_GAIN:g}; and PI-2SMC (chapter-4 gains), whose discontinuity acts on s'' "
        "so that u is continuous. Beyond the thesis (docs/derivations.md), on the same set-up: "
        f"super-twisting with sign ({gains_text(SUPER_TWISTING.gains)}; "
        f"{SUPER_TWISTING.origin.removeprefix('beyond the thesis; ')}) and nonsingular "
        f"terminal SMC with sat ({gains_text(TERMINAL.gains)}; "
        f"{TERMINAL.origin.removeprefix('beyond the thesis; ')}); with the switching "
        "function each is meant with, adaptive SMC, adaptive super-twisting, fixed-time, "
        "predefined-time, nonsingular fast terminal, integral and discrete-time (Gao) SMC, "
        "each with smcjax's gains (in the table's labels' order: "
        + "; ".join(f"{law.name}: {gains_text(law.gains)}" for law, _ in FAMILIES)
        + "); the higher-order sliding modes on the angle error itself, of relative degree 2: "
        f"twisting ({gains_text(TWISTING.gains)}; "
        f"{TWISTING.origin.removeprefix('beyond the thesis; ')}), the quasi-continuous 2-SMC "
        f"({gains_text(QUASI_CONTINUOUS.gains)}) and hosm of order 2 "
        f"({gains_text(HOSM.gains)}: the same law, computed by the arbitrary-order recursion); "
        f"and the constant-rate PID-SMC with sign and ksc = {SWITCHING_GAIN:g} whose "
        "switching term is discretised implicitly (the implicit Euler step of the "
        "set-valued sign at each 1 ms sample). Chattering index: the "
        "total variation of u, sum |u_n - u_(n-1)|, over the whole run and over the sliding "
        f"phase t >= {SLIDING_FROM:g} s; the largest step max |u_n - u_(n-1)| in that phase; "
        f"and the high-frequency power, the mean square of u minus its "
        f"{base.simulation.hf_tau:g} s low-pass.",
        "Why two settings. With the thesis's power-rate term ksc |s|^alpha, alpha = "
        f"{alpha:g}, the switching action vanishes as s -> 0, so it cannot hold s = 0 against "
        "the matched disturbance Kd d: s settles where k |s| + ksc |s|^alpha balances "
        "Kd |d| instead of at 0, there is no sliding on s = 0, and the switching function "
        f"hardly matters. With alpha = 0 and ksc = {SWITCHING_GAIN:g} > Kd |d|_max = "
        f"{PID_SMC.gains['Kd'] * amplitude:g} the law slides on s = 0 and the switching "
        "function sets the chattering.",
    )
    table = section.table(
        Table(
            "Chattering index",
            [
                "law",
                "chattering TV(u) [N]",
                f"TV(u), t >= {SLIDING_FROM:g} s [N]",
                f"max step of u, t >= {SLIDING_FROM:g} s [N]",
                "HF power [N^2]",
                "max |u| [N]",
                "effort int u^2 [N^2 s]",
                "ISE [rad^2 s]",
                "steady-state |e| [rad]",
            ],
            [],
        )
    )
    results = {}
    for label, r in runs.items():
        m = r.metrics
        results[label] = {
            "chattering": m["chattering"],
            "sliding_chattering": sliding_chattering(r),
            "largest_step": largest_step(r),
            **{
                k: m[k]
                for k in (
                    "chattering_hf_power",
                    "max_abs_u",
                    "effort",
                    "ise",
                    "steady_state_error",
                )
            },
        }
        table.add(label, *results[label].values())
    section.data["measures"] = results
    thesis = {k: r for k, r in results.items() if k not in beyond}
    smooth = min(r["sliding_chattering"] for r in thesis.values())
    chattering = [k for k, r in thesis.items() if r["sliding_chattering"] > 2.0 * smooth]
    calm = [k for k in thesis if k not in chattering]
    section.text(
        "**Findings.** The smallest variation of u in the sliding phase among the thesis's "
        f"laws, TV(u) = {smooth:.3g} N, is about what rejecting d = {amplitude:g} sin t takes. "
        + (
            f"{'; '.join(chattering)} chatter"
            + " ("
            + ", ".join(f"{results[k]['sliding_chattering']:.3g} N" for k in chattering)
            + "): the sign function switches u between the limits at the sample rate. "
            if chattering
            else "No law chatters. "
        )
        + f"{'; '.join(calm)} stay within a factor 2 of it. The thesis adopts sat for the "
        "first-order laws and credits the second-order law with removing chattering: both "
        "hold here, and so does tanh; with the thesis's own power-rate gains even sign does "
        "not chatter, because the switching term vanishes near s = 0.",
    )
    sta, nts = (results[label] for label in beyond[:2])
    jumps = max(thesis, key=lambda k: thesis[k]["largest_step"])
    section.text(
        f"**Beyond the thesis.** {beyond[0]}: steady-state |e| = "
        f"{sta['steady_state_error']:.2g} rad, largest step of u {sta['largest_step']:.3g} N "
        f"(the thesis's largest: {thesis[jumps]['largest_step']:.3g} N, {jumps}), HF power "
        f"{sta['chattering_hf_power']:.3g} N^2 (the thesis's smallest: "
        f"{min(r['chattering_hf_power'] for r in thesis.values()):.3g} N^2). Its sign acts on "
        "v', so v moves by k2 T per sample and u by steps that shrink with the sample time T: "
        "a continuous control. Their sum, TV(u) = "
        f"{sta['sliding_chattering']:.3g} N, does not shrink with T, because v' still "
        f"alternates at the sample rate. {beyond[1]}: steady-state |e| = "
        f"{nts['steady_state_error']:.2g} rad, TV(u) = {nts['sliding_chattering']:.3g} N, "
        f"largest step {nts['largest_step']:.3g} N: its switching term k sw(s) acts on u "
        "directly, so it needs the boundary layer as the first-order laws do, and inside the "
        "layer its convergence is no longer finite-time.",
    )
    explicit_label = next(k for k in thesis if k.startswith("PID-SMC, sign, alpha = 0"))
    explicit, implicit_run = results[explicit_label], results[implicit_label]
    others = beyond[2 : 2 + len(FAMILIES)]
    section.text(
        "The other laws beyond the thesis, TV(u) in the sliding phase: "
        + "; ".join(f"{label} {results[label]['sliding_chattering']:.3g} N" for label in others)
        + ". Those whose switching term is a sign acting on u (adaptive SMC, Gao's law) chatter "
        "at the sample rate like PID-SMC with sign; the continuous ones (adaptive "
        "super-twisting, the fixed- and predefined-time laws, whose |s|^p sign(s) vanishes at "
        "s = 0) and those with sat do not. The implicit discretisation of the sign: TV(u) = "
        f"{implicit_run['sliding_chattering']:.3g} N against {explicit['sliding_chattering']:.3g}"
        f" N for the explicit law with the same gains ({explicit_label}), largest step "
        f"{implicit_run['largest_step']:.3g} N against {explicit['largest_step']:.3g} N, "
        f"steady-state |e| = {implicit_run['steady_state_error']:.2g} rad against "
        f"{explicit['steady_state_error']:.2g} rad: the switching term lands s on zero at "
        "each sample instead of overshooting it.",
    )
    higher = beyond[2 + len(FAMILIES) : len(BEYOND_THESIS)]
    twisting, qc, hosm = (results[label] for label in higher)
    section.text(
        "**Higher-order sliding modes.** "
        + "; ".join(
            f"{label}: steady-state |e| = {results[label]['steady_state_error']:.2g} rad, "
            f"TV(u) = {results[label]['sliding_chattering']:.3g} N, largest step "
            f"{results[label]['largest_step']:.3g} N"
            for label in higher
        )
        + ". They hold e and e' themselves at zero, to O(T^2) and O(T) in the sample time "
        "T, with no surface between. Neither is a continuous control on a sampled loop: "
        "twisting switches u with the signs of e and e' at every sample, a jump of up to "
        "2 (r1 + r2)/|G|; the quasi-continuous u, continuous except at e = e' = 0, is "
        "evaluated within O(T^2) of that point, where its ratio changes sign from sample to "
        f"sample. Their TV(u), {twisting['sliding_chattering']:.3g} N and "
        f"{qc['sliding_chattering']:.3g} N, is of the order of the sign-switching PID-SMC's "
        f"({thesis[jumps]['sliding_chattering']:.3g} N), against super-twisting's "
        f"{sta['sliding_chattering']:.3g} N, whose discontinuity acts on v'. hosm of order 2 "
        "is the quasi-continuous law computed by the arbitrary-order recursion: "
        + (
            "its row is that law's to rounding."
            if all(math.isclose(hosm[k], qc[k], rel_tol=1e-9, abs_tol=1e-15) for k in qc)
            else f"its TV(u) is {hosm['sliding_chattering']:.3g} N."
        ),
    )
    # The thesis's laws only: twenty overlaid traces hide each other (the others: the table).
    plotted = [label for label in runs if label not in beyond]
    plot_signals(
        [runs[label] for label in plotted],
        base.plant.plant().state_names,
        ("control", "surface"),
        ctx.figure_path("chattering_zoom.png"),
        labels=plotted,
        title=f"Control input and sliding variable, zoom on t = {ZOOM[0]:g}-{ZOOM[1]:g} s",
        zoom=ZOOM,
    )
    section.figure(
        "chattering_zoom.png",
        "A zoom of u and s for each switching function and the second-order law (the laws "
        "beyond the thesis: the table above).",
    )
    return section
