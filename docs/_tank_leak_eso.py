"""The figure and numbers of docs/tank-bridge.md's "Output feedback": the tank with a leak,
the integral alone against an ESO that cancels its disturbance estimate.

    python docs/_tank_leak_eso.py [--out docs/figures/tank_leak_eso.png]

``examples/conical_tank_leak.toml`` (PI-SMC, Ts = 20 ms, the leak 15 sqrt(h) opening at
100 s) run by the JAX core twice: as it is, where the law's integral alone works the leak's
offset away, and with ``[sensor] measure = ["h"]`` and ``[estimator] kind = "eso", omega_o =
20, compensate = true``. The same two loops under sensor noise (0.01 cm, the exported
realisation) give the second table. Each loop is also run by the NumPy bridge
(``simulate_sampled``, the noisy ones fed the core's realisation), and the largest difference
of the level is printed: the figure is the bridge's loop as much as the core's.

Prints the Markdown tables the page quotes and writes the figure (100 dpi).
"""

import argparse
import tomllib
from pathlib import Path

import numpy as np

import smcjax as sj
from smcjax._spec.schema import gains_document, scenario_from_dict
from smcjax.bridge import parse_gains, simulate_sampled
from smcjax.bridge.tank import affine_terms

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "conical_tank_leak.toml"
FIGURE = ROOT / "docs" / "figures" / "tank_leak_eso.png"
ESO = {"kind": "eso", "omega_o": 20.0, "compensate": True}
NOISE = 0.01  # cm: the sensor noise of the second table
BAND = 1e-3  # cm: "recovered" = |e| stays below this


def run(data: dict, estimator: dict | None, noise: float):
    """The core's and the bridge's trace of the example with this estimator and noise."""
    data = dict(data)
    if estimator is not None or noise > 0:
        data["sensor"] = {"measure": ["h"], "noise": {"h": noise}}
    if estimator is not None:
        data["estimator"] = estimator
    scenario = scenario_from_dict(data)
    system, params, x0, config = sj.build_closed_loop(scenario)
    core = sj.simulate(system, scenario.controller.gains, params, x0, config)
    realisation = sj.sensor_noise(scenario)[1] if noise > 0 else None
    bridge = simulate_sampled(
        parse_gains(gains_document(scenario, scenario.controller.gains)), noise=realisation
    )
    h = np.asarray(core.states)[:, 0]
    difference = float(np.abs(bridge.h - h).max())
    return core, bridge, difference


def measures(core, leak_start: float, t1: float) -> dict:
    t, e = np.asarray(core.ts), np.asarray(core.e)
    after = t >= leak_start
    outside = np.flatnonzero(after & (np.abs(e) >= BAND))
    return {
        "ise": float(np.trapezoid(e[after] ** 2, t[after])),
        "peak": float(np.abs(e[after]).max()),
        "recovery": float(t[outside[-1]] - leak_start) if outside.size else 0.0,
        "never": bool(outside.size and outside[-1] == t.size - 1),
        "offset": float(abs(np.mean(e[t >= t1 - 50.0]))),
    }


def table(rows: dict, title: str) -> str:
    lines = [
        f"| {title} | ISE after the leak [cm^2 s] | peak error [cm] | back within "
        f"{BAND:g} cm after [s] | mean error, last 50 s [cm] | bridge - core, level [cm] |",
        "|---|---|---|---|---|---|",
    ]
    for name, (m, difference) in rows.items():
        recovery = "never" if m["never"] else f"{m['recovery']:.3g}"
        lines.append(
            f"| {name} | {m['ise']:.3g} | {m['peak']:.3g} | {recovery} | {m['offset']:.2g} | "
            f"{difference:.1g} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(FIGURE))
    out = Path(parser.parse_args().out)
    data = tomllib.loads(EXAMPLE.read_text())
    params = data["plant"]["params"]
    leak_start, t1 = params["leak_start"], data["simulation"]["t1"]
    runs, noisy = {}, {}
    for label, estimator in (("integral alone", None), ("ESO, omega_o = 20, compensate", ESO)):
        runs[label] = run(data, estimator, 0.0)
        noisy[label] = run(data, estimator, NOISE)
    for rows, title in ((runs, "loop"), (noisy, f"loop, sensor noise {NOISE:g} cm")):
        print(table({k: (measures(c, leak_start, t1), d) for k, (c, _, d) in rows.items()}, title))
        print()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Left: the minute after the leak; right: its first second.
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
    windows = ((leak_start - 2.0, leak_start + 60.0), (leak_start - 0.1, leak_start + 1.0))
    core = runs["ESO, omega_o = 20, compensate"][0]
    t = np.asarray(core.ts)
    h = np.asarray(core.states)[:, 0]
    # What the model lacks once the leak is open: -leak sqrt(h) / A(h) on the level's rate.
    scenario = scenario_from_dict(data)
    tank = parse_gains(gains_document(scenario, scenario.controller.gains)).model
    leak = np.array(
        [-params["leak"] * np.sqrt(x) * affine_terms(x, tank)[1] if s >= leak_start else 0.0
         for s, x in zip(t, h, strict=True)]
    )  # fmt: skip
    for column, (lo, hi) in enumerate(windows):
        top, bottom = axes[0, column], axes[1, column]
        shown = (t >= lo) & (t <= hi)
        for (label, (run_, _, _)), style in zip(runs.items(), ("C0", "C3"), strict=True):
            top.plot(t[shown], np.asarray(run_.e)[shown], style, label=label)
        bottom.plot(t[shown], leak[shown], "0.4", lw=2.5, label="the leak: -leak sqrt(h) / A(h)")
        bottom.plot(t[shown], np.asarray(core.estimator_state)[shown, 1], "C3", label="ESO's f^")
        for axis in (top, bottom):
            axis.axvline(leak_start, color="0.6", lw=0.8, ls="--")
        bottom.set_xlabel("t [s]")
    axes[0, 0].set_ylabel("level error h_d - h [cm]")
    axes[1, 0].set_ylabel("disturbance on h' [cm/s]")
    axes[0, 0].legend()
    axes[1, 0].legend(loc="center right")
    axes[0, 1].set_title("the first second")
    axes[0, 0].set_title("the minute after the leak opens")
    fig.suptitle("Conical tank, leak 15 sqrt(h) from 100 s (examples/conical_tank_leak.toml)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")


if __name__ == "__main__":
    main()
