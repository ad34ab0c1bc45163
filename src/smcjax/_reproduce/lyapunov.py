"""Case 9: the Lyapunov check (3.20)-(3.29): the fraction of time with s s' <= 0 outside the
boundary layer, per law, as run and under the ideal conditions of the proof."""

import math

from ..plot import plot_phase_portrait
from ..signals import ConstantDisturbance, PulseDisturbance, SineDisturbance
from .context import STATED, Context
from .report import Section, Table
from .runs import with_settings

KEY = "lyapunov"
STEPS = 1
SECOND_ORDER = ("pi_2smc", "pi_2smc_pd")
# The disturbance field that sets each kind's size.
DISTURBANCE_SIZE = {
    PulseDisturbance: "area",
    SineDisturbance: "amplitude",
    ConstantDisturbance: "value",
}
PORTRAITS = (
    ("stabilisation", "proposed PID-SMC"),
    ("swing-up (reduced)", "1-SMC"),
    ("swing-up (reduced)", "proposed PID-SMC"),
    ("chapter 4 swing-up", "PI-2SMC"),
    ("chapter 4 swing-up", "PI-2SMC + PD-SMC"),
    ("conical tank", "PI-SMC (tank)"),
)


def ideal_system(system):
    """The system under the proof's assumptions: no disturbance, no actuator limit."""
    settings = {"u_limit": math.inf}
    field = DISTURBANCE_SIZE.get(type(system.disturbance))
    if field is not None:
        settings[f"disturbance_{field}"] = 0.0
    return with_settings(system, **settings)


def run(ctx: Context) -> Section:
    section = Section(KEY, "Case 9: the Lyapunov check, s s' <= 0 outside the boundary layer")
    section.text(
        "V = s^2/2 has V' = s s'. Under the ideal reaching law (3.16) V' = -k s^2 - ksc "
        "|s|^(alpha+1) <= 0; (3.29) drops the boundary-layer factor, so the claim holds only "
        "outside |s| <= phi. The metric `lyapunov_fraction` is the fraction of grid points "
        "with |s| > phi at which s s' <= 0, s' taken along the actual closed loop. 'Ideal' "
        "reruns the stated gains with the proof's assumptions: the exact model, no "
        "disturbance, no actuator limit (and no leak for the tank). For the second-order laws "
        "the thesis's function is V = s^2/2 + s'^2/2 (4.14); the first-order check still says "
        "whether |s| decreases. The PID baseline has no sliding surface and is left out.",
    )
    table = section.table(
        Table(
            "Fraction of time with s s' <= 0 outside |s| <= phi",
            ["case", "law", "stated gains", "MPSO-tuned", "stated, ideal", "reaching time [s]"],
            [],
        )
    )
    results = []
    sliding = [loop for loop in ctx.compared if loop.scenario.controller.name != "pid"]
    for loop in sliding:
        params = loop.scenario.plant.parameters()
        if hasattr(params, "leak"):
            params = params._replace(leak=0.0)
        ideal = loop.simulate(loop.gains[STATED], system=ideal_system(loop.system), params=params)
        row = {
            "case": loop.case,
            "law": loop.law,
            "stated": loop.run(STATED).metrics["lyapunov_fraction"],
            "MPSO": loop.run("MPSO").metrics["lyapunov_fraction"],
            "ideal": ideal.metrics["lyapunov_fraction"],
            "reaching_time": loop.run(STATED).metrics["reaching_time"],
        }
        results.append(row)
        table.add(*row.values())
    section.data["fractions"] = results
    order = {loop.law: loop.scenario.controller.name in SECOND_ORDER for loop in sliding}
    first = min(r["ideal"] for r in results if not order[r["law"]])
    second = min(r["ideal"] for r in results if order[r["law"]])
    section.text(
        "**Findings.** Under the ideal conditions the first-order laws keep s s' <= 0 outside "
        f"the layer (smallest fraction {first:.3f}; a sampled law can overstep the layer by "
        "one sample), as (3.29) says. The second-order laws impose their law on s'', which "
        "lets s swing through zero and back: s s' > 0 there is allowed by (4.14), whose V "
        f"also holds s'^2/2 (smallest fraction {second:.3f}). As run, the disturbance and the "
        "actuator limit break V' <= 0 for part of the time: during saturation a law cannot "
        "impose its reaching law, and a disturbance larger than the reaching term pushes s "
        "outwards (3.25).",
    )
    loops = {(loop.case, loop.law): loop for loop in sliding}
    chosen = [loops[key] for key in PORTRAITS if key in loops]
    plot_phase_portrait(
        [loop.run(STATED) for loop in chosen],
        ctx.figure_path("lyapunov_phase.png"),
        labels=[
            f"{loop.law}, {loop.case}: {loop.run(STATED).metrics['lyapunov_fraction']:.2f}"
            for loop in chosen
        ],
        boundaries=[float(loop.system.controller.boundary) for loop in chosen],
        title="Phase portraits (s, s'), stated gains; fraction with s s' <= 0 outside the layer",
    )
    section.figure("lyapunov_phase.png", "Sliding phase portraits; red: s s' > 0.")
    ctx.progress.advance("Lyapunov check")
    return section
