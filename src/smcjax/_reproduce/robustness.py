"""Case 5: every compared loop at +-10 % variation of the true plant's physical parameters,
the controller's model kept at the nominal values."""

import math

from .context import STATED, TUNED, Context
from .report import Section, Table
from .runs import VARIED_PARAMETERS, Request, variation_corners

KEY = "robustness"
# One progress step per compared loop of the cases run before it (reproduce counts their LOOPS).
STEPS_PER_LOOP = 1
SPREAD = 0.1

COLUMNS = [
    "case",
    "law",
    "gains",
    "corners",
    "ISE nominal",
    "ISE worst",
    "settling nominal [s]",
    "settling worst [s]",
    "corners not settled",
    "overshoot worst",
    "steady-state |e| worst",
    "diverged",
]


def _worst(values, nan_is_worst=False) -> float:
    if nan_is_worst and any(math.isnan(v) for v in values):
        return math.nan
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


def _held(summary) -> bool:
    """No corner diverged, and every corner settled if the nominal loop did."""
    if summary["diverged"]:
        return False
    return math.isnan(summary["settling_nominal"]) or summary["not_settled"] == 0


def _tank_holdable(loops, all_corners) -> dict:
    """The highest level the pump holds with the leak open, at each corner of the tank's box."""
    out = {}
    for loop in loops:
        if loop.scenario.plant.name != "conical_tank":
            continue
        target = loop.scenario.reference.fields["value"]
        for corner in variation_corners("conical_tank", all_corners, SPREAD):
            p = loop.scenario.plant.parameters(corner)
            level = min(p.H, (p.F_in_max / (p.discharge + p.leak)) ** 2)
            out[", ".join(f"{k} x {v:g}" for k, v in corner.items())] = {
                "holdable_with_leak": level,
                "set_point": target,
            }
    return out


def _tank_text(holdable: dict) -> list:
    short = {k: v for k, v in holdable.items() if v["holdable_with_leak"] < v["set_point"]}
    if not short:
        return []
    return [
        "The tank's set-point is infeasible once the leak opens at "
        + "; ".join(
            f"{k} (the pump holds {v['holdable_with_leak']:.1f} cm)" for k, v in short.items()
        )
        + ": no law can hold the level there, and the loop settles below it."
    ]


def run(ctx: Context) -> Section:
    loops = ctx.compared
    section = Section(KEY, "Case 5: robustness to +-10 % parameter variation")
    plants = sorted({loop.scenario.plant.name for loop in loops})
    varied = "; ".join(f"{p}: {', '.join(VARIED_PARAMETERS[p])}" for p in plants)
    section.text(
        "Every closed loop of cases 1-4 and 6 again, with the true plant's physical "
        f"parameters scaled by {1 - SPREAD:g} or {1 + SPREAD:g} ({varied}); "
        + (
            "all 2^n corners of the box"
            if ctx.settings.all_corners
            else "the all-low and the all-high corner (--quick; the full run takes all 2^n)"
        )
        + ". The controller's model keeps the nominal parameters, so each corner is a model "
        "mismatch the law has to reject; the tank's controller measures the true level and "
        "reads it through its nominal cone (R, H). 'Worst' is the largest value over the "
        "corners; a settling time that is not reached by t1 counts as worst (and is counted under "
        "'corners not settled'). For case 1 the settling time of the core metric includes the "
        "recovery from the pulse.",
    )
    table = section.table(Table("Nominal and worst corner", COLUMNS, []))
    results = []
    for loop in loops:
        corners = variation_corners(loop.scenario.plant.name, ctx.settings.all_corners, SPREAD)
        varied = [loop.scenario.plant.parameters(c) for c in corners]
        requests = [Request(loop.gains[s], params=p) for s in (STATED, TUNED) for p in varied]
        varied_runs = loop.simulate_many(requests)
        for index, source in enumerate((STATED, TUNED)):
            nominal = loop.run(source).metrics
            chunk = varied_runs[index * len(corners) : (index + 1) * len(corners)]
            metrics = [r.metrics for r in chunk]
            settling = [m["settling_time"] for m in metrics]
            summary = {
                "case": loop.case,
                "law": loop.law,
                "gains": source,
                "corners": len(corners),
                "ise_nominal": nominal["ise"],
                "ise_worst": _worst([m["ise"] for m in metrics]),
                "settling_nominal": nominal["settling_time"],
                "settling_worst": _worst(settling, nan_is_worst=True),
                "not_settled": sum(math.isnan(v) for v in settling),
                "overshoot_worst": _worst([m["overshoot"] for m in metrics]),
                "steady_state_error_worst": _worst([m["steady_state_error"] for m in metrics]),
                "diverged": sum(m["diverged"] for m in metrics),
            }
            results.append(summary)
            table.add(*summary.values())
        ctx.progress.advance(f"robustness: {loop.case}, {loop.law}")
    section.data["summary"] = results
    section.data["tank_holdable"] = _tank_holdable(loops, ctx.settings.all_corners)
    held = [r for r in results if _held(r)]
    failed = [f"{r['law']} ({r['case']}, {r['gains']} gains)" for r in results if not _held(r)]
    section.text(
        f"**Findings.** {len(held)} of {len(results)} loops (law and gain set) settle in every "
        "corner if they settle nominally, and none diverges"
        + (f"; the others: {'; '.join(failed)}." if failed else ".")
        + " The worst-corner ISE and settling times above quantify the degradation; the "
        "thesis states robustness to +-10 % variation without numbers.",
        *_tank_text(section.data["tank_holdable"]),
    )
    return section
