"""Matplotlib figures for responses, errors, control, sliding phase portraits, convergence
curves, Pareto fronts, Monte Carlo validation histograms, chattering (predicted beside
simulated) and metric tables. Used by the CLI, ``smcjax reproduce`` and the notebooks.

:func:`phase_portrait` is the one that simulates: it runs a scenario's closed loop from a
grid of initial states (JAX is imported when it is called).

The functions of rollouts take them by duck typing: anything with ``ts``, ``states``, ``u``, ``e``,
``s`` and ``reference`` arrays (a :class:`smcjax.Solution`, or the NumPy runs of
``smcjax reproduce``); the chattering figures take :func:`smcjax.chattering`'s and
:func:`smcjax.chattering_sweep`'s results. Each returns the figure and, given ``path``,
writes it as a PNG and closes it.

The non-interactive Agg backend is selected unless ``MPLBACKEND`` names one (Jupyter's
kernel does, so figures show inline in notebooks).
"""

import os
from pathlib import Path

import matplotlib

if "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ._spec.errors import ConfigError  # noqa: E402
from ._spec.files import atomic_write  # noqa: E402
from ._spec.text import quoted  # noqa: E402

DPI = 100
STATE_UNITS = {
    "theta": "rad",
    "omega": "rad/s",
    "x": "m",
    "v": "m/s",
    "h": "cm",
    "x1": "",
    "x2": "1/s",
}
# Units of the control input u, keyed by the plant's output column.
CONTROL_UNITS = {"theta": "N", "h": "cm^3/s", "x1": ""}


def _output_column(state_names):
    return "h" if "h" in state_names else ("theta" if "theta" in state_names else state_names[0])


def _with_unit(text, unit):
    return f"{text} [{unit}]" if unit else text


def _save(fig, path, **savefig):
    """Write the figure atomically (a failed write keeps the earlier file), in the format its
    suffix names (PNG without one), and close it."""
    if path:
        suffix = Path(path).suffix.lower().lstrip(".") or "png"
        try:
            with atomic_write(path, "wb") as handle:
                fig.savefig(handle, dpi=DPI, format=suffix, **savefig)
        finally:
            plt.close(fig)
    return fig


def _as_list(solutions):
    return list(solutions) if isinstance(solutions, list | tuple) else [solutions]


def _signal(sol, name, state_names):
    """The time series and axis label of one named signal of a rollout."""
    column = _output_column(state_names)
    unit = STATE_UNITS.get(column, "")
    if name == "output":
        index = list(state_names).index(column)
        return np.asarray(sol.states)[:, index], _with_unit(f"output {column}", unit)
    if name == "error":
        return np.asarray(sol.e), _with_unit("error e = y_d - y", unit)
    if name == "control":
        return np.asarray(sol.u), _with_unit("control u", CONTROL_UNITS.get(column, ""))
    if name == "surface":
        return np.asarray(sol.s), "sliding variable s"
    if name in state_names:
        index = list(state_names).index(name)
        return np.asarray(sol.states)[:, index], _with_unit(name, STATE_UNITS.get(name, ""))
    valid = ", ".join(("output", "error", "control", "surface", *state_names))
    raise ValueError(f"unknown signal {name!r}; valid: {valid}")


def plot_signals(
    solutions,
    state_names,
    signals=("output", "error", "control"),
    path=None,
    *,
    labels=None,
    title=None,
    zoom=None,
    events=(),
):
    """Stacked time plots of named signals of one or several rollouts.

    Parameters
    ----------
    solutions : rollout or list of rollouts
    state_names : the plant's state names (they pick the output column and the units)
    signals : names among ``output`` (drawn with the reference y_d), ``error``, ``control``,
        ``surface`` and the plant's state names, one panel each
    path : PNG to write (the figure is returned either way)
    labels : legend labels, one per rollout
    title : figure title
    zoom : optional (t_start, t_end) for the time axis; the y axes follow the visible data
    events : (time, text) pairs drawn as labelled vertical lines (e.g. a pulse or a leak)
    """
    solutions = _as_list(solutions)
    labels = list(labels) if labels else [None] * len(solutions)
    fig, axes = plt.subplots(
        len(signals), 1, figsize=(8, 2.3 * len(signals) + 0.9), sharex=True, squeeze=False
    )
    axes = axes[:, 0]
    for ax, name in zip(axes, signals, strict=True):
        for sol, label in zip(solutions, labels, strict=True):
            values, ylabel = _signal(sol, name, state_names)
            ax.plot(np.asarray(sol.ts), values, label=label, lw=1.2)
        if name == "output":
            ax.plot(
                np.asarray(solutions[0].ts),
                np.asarray(solutions[0].reference),
                "k--",
                lw=1,
                label="reference y_d",
            )
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        for time, text in events:
            ax.axvline(time, color="0.4", ls=":", lw=1)
            if ax is axes[0]:
                ax.annotate(
                    text,
                    (time, 1.0),
                    xycoords=("data", "axes fraction"),
                    fontsize=8,
                    ha="left",
                    va="bottom",
                )
        if zoom:
            _zoom(ax, zoom)
    axes[-1].set_xlabel("time t [s]")
    if any(label is not None for label in labels) or "output" in signals:
        axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title or "closed-loop response")
    fig.tight_layout()
    return _save(fig, path)


def _zoom(ax, window):
    """Limit the time axis to ``window`` and fit the y axis to the lines inside it."""
    ax.set_xlim(*window)
    low, high = np.inf, -np.inf
    for line in ax.get_lines():
        x, y = (np.asarray(v, dtype=float) for v in line.get_data())
        if x.size < 2:
            continue
        inside = (x >= window[0]) & (x <= window[1]) & np.isfinite(y)
        if inside.any():
            low, high = min(low, y[inside].min()), max(high, y[inside].max())
    if np.isfinite(low) and np.isfinite(high):
        pad = 0.05 * (high - low) or 0.05 * max(abs(high), 1e-12)
        ax.set_ylim(low - pad, high + pad)


def plot_response(solutions, state_names, path=None, *, labels=None, title=None, zoom=None):
    """Output vs reference, error and control input of one or several rollouts.

    Parameters
    ----------
    solutions : Solution or list of Solution
    state_names : the plant's state names (to pick the output column)
    path : PNG to write (the figure is returned either way)
    labels : legend labels, one per solution
    zoom : optional (t_start, t_end) for the time axis
    """
    return plot_signals(
        solutions,
        state_names,
        ("output", "error", "control"),
        path,
        labels=labels,
        title=title,
        zoom=zoom,
    )


def surface_rate(solution):
    """s' along a rollout by central differences of the sampled s (one-sided at the ends)."""
    s = np.asarray(solution.s, dtype=float)
    ts = np.asarray(solution.ts, dtype=float)
    return np.gradient(s, ts)


def plot_phase_portrait(solutions, path=None, *, labels=None, boundaries=None, title=None):
    """The sliding variable's phase portrait (s, s'), one panel per rollout.

    The boundary layer |s| <= phi is shaded grey; outside it, the quadrants where
    s s' > 0 (V = s^2/2 growing, the Lyapunov condition (3.20)-(3.29) violated) are shaded red.

    Parameters
    ----------
    solutions : rollout or list of rollouts
    labels : panel titles, one per rollout
    boundaries : the boundary-layer half-width phi of each rollout's law (None: no layer)
    """
    solutions = _as_list(solutions)
    labels = list(labels) if labels else [None] * len(solutions)
    boundaries = list(boundaries) if boundaries else [None] * len(solutions)
    columns = min(3, len(solutions))
    rows = -(-len(solutions) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.6 * rows), squeeze=False)
    for ax in axes.flat[len(solutions) :]:
        ax.axis("off")
    for ax, sol, label, phi in zip(axes.flat, solutions, labels, boundaries, strict=False):
        s, ds = np.asarray(sol.s, dtype=float), surface_rate(sol)
        finite = np.isfinite(s) & np.isfinite(ds)
        ax.plot(s[finite], ds[finite], lw=1)
        ax.plot(s[finite][:1], ds[finite][:1], "o", color="C1", label="start")
        reach = max(np.max(np.abs(s[finite]), initial=0.0), 1e-12) * 1.05
        rate = max(np.max(np.abs(ds[finite]), initial=0.0), 1e-12) * 1.05
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-rate, rate)
        inner = phi if phi is not None else 0.0
        ax.fill_between([inner, reach], 0, rate, color="red", alpha=0.08, lw=0)
        ax.fill_between([-reach, -inner], -rate, 0, color="red", alpha=0.08, lw=0)
        if phi is not None:
            ax.axvspan(-phi, phi, color="0.5", alpha=0.25, lw=0, label=f"|s| <= phi = {phi:g}")
        ax.axhline(0, color="0.3", lw=0.6)
        ax.axvline(0, color="0.3", lw=0.6)
        ax.set_xlabel("sliding variable s")
        ax.set_ylabel("s' [s per second]")
        ax.set_title(label or "phase portrait", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower left", fontsize=7)
    fig.suptitle(title or "sliding phase portraits (red: s s' > 0)")
    fig.tight_layout()
    return _save(fig, path)


# The most initial states per axis of a phase portrait: 50 x 50 rollouts in one call.
MAX_PORTRAIT_POINTS = 50
# Points per axis of the grid on which the portrait evaluates the sliding variable.
SURFACE_RESOLUTION = 121


def _portrait_axes(states, state_names, where):
    """The indices of the two display components a phase portrait plots."""
    names = list(state_names)
    if len(names) < 2:
        raise ConfigError(
            f"{where}: a phase portrait needs a plant with two states or more; the plant has "
            f"{len(names)} ({', '.join(names)})"
        )
    if states is None:
        first = names.index(_output_column(names))
        return (first, first + 1) if first + 1 < len(names) else (first - 1, first)
    if (
        not isinstance(states, list | tuple)
        or len(states) != 2
        or not all(isinstance(n, str) and n in names for n in states)
        or states[0] == states[1]
    ):
        raise ConfigError(
            f"{where}: states must be two different names among {', '.join(names)}, got "
            f"{quoted(states)}"
        )
    return names.index(states[0]), names.index(states[1])


def _portrait_span(span, x0, axes, where):
    """``((lo, hi), (lo, hi))`` of the plotted plane (default +-2 |x0_i|, +-1 where 0)."""
    if span is None:
        widths = [2.0 * abs(x0[i]) or 1.0 for i in axes]
        return tuple((-w, w) for w in widths)
    try:
        box = np.asarray(span, dtype=float)
    except (TypeError, ValueError):
        box = None
    if box is None or box.shape != (2, 2) or not np.all(np.isfinite(box)):
        raise ConfigError(
            f"{where}: span must be ((lo, hi), (lo, hi)), finite, got {quoted(span)}"
        )
    if not np.all(box[:, 0] < box[:, 1]):
        raise ConfigError(f"{where}: span needs lo < hi on both axes, got {box.tolist()}")
    return tuple(tuple(float(v) for v in row) for row in box)


def phase_portrait(
    scenario,
    path=None,
    *,
    gains=None,
    states=None,
    span=None,
    points=5,
    t1=None,
    title=None,
):
    """The closed loop's phase portrait: trajectories from a grid of initial states in the
    plane of two display states, with the sliding surface s = 0 drawn.

    The ``points`` x ``points`` rollouts run as one vmapped, compiled call of the scenario's
    own rollout (its solver, mode and disturbance); the other state components start at the
    scenario's x0. The surface is s = 0 on the plane at t = 0 with the controller's states at
    rest (I = 0), the surface every trajectory starts from (a PID surface moves with I); a
    ``sat`` or ``tanh`` law's boundary layer |s| <= phi is shaded. Not to be confused with
    :func:`plot_phase_portrait`, the sliding variable's (s, s') plane of given rollouts.

    Parameters
    ----------
    scenario : Scenario
    path : figure to write (the figure is returned either way)
    gains : GAINS document, its path or a mapping of every gain (default: the scenario's)
    states : two display state names (default: the output and its rate, e.g. theta, omega)
    span : ((lo, hi), (lo, hi)) of the initial states and the plotted plane (default
        +-2 |x0_i| of the scenario's x0 on each axis, +-1 where that is 0)
    points : initial states per axis, 2 to :data:`MAX_PORTRAIT_POINTS`
    t1 : horizon [s] (default the scenario's)
    title : figure title
    """
    from ._spec.schema import Scenario
    from ._spec.schema.values import whole_number

    where = "phase_portrait"
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"{where}: expected a Scenario (smcjax.load_scenario), got "
            f"{quoted(type(scenario).__name__)}"
        )
    names = scenario.plant.info.states
    axes = _portrait_axes(states, names, where)
    x0 = tuple(scenario.simulation.x0)
    box = _portrait_span(span, x0, axes, where)
    points = whole_number(points, f"{where}: points", 2)
    if points > MAX_PORTRAIT_POINTS:
        raise ConfigError(f"{where}: points must be <= {MAX_PORTRAIT_POINTS}, got {points}")
    if gains is not None:
        from .interop.base import scenario_with_gains

        scenario = scenario_with_gains(scenario, gains, where)
    if t1 is not None:
        scenario = scenario.replace(t1=t1)

    from ._sim.portrait import portrait

    grid_x, grid_y = (np.linspace(lo, hi, points) for lo, hi in box)
    starts = np.tile(np.asarray(x0, dtype=float), (points * points, 1))
    mesh = np.stack(np.meshgrid(grid_x, grid_y, indexing="xy"), axis=-1)
    starts[:, list(axes)] = mesh.reshape(-1, 2)
    fine = [np.linspace(lo, hi, SURFACE_RESOLUTION) for lo, hi in box]
    data = portrait(scenario, axes, starts, x0, np.stack(np.meshgrid(*fine), axis=-1))

    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    X, Y, S = data.grid[..., 0], data.grid[..., 1], data.surface
    controller = scenario.controller
    if controller.switching in ("sat", "tanh") and np.any(np.isfinite(S)):
        phi = controller.boundary
        ax.contourf(X, Y, S, levels=[-phi, phi], colors=["0.5"], alpha=0.25)
        ax.plot([], [], color="0.5", alpha=0.5, lw=6, label=f"|s| <= phi = {phi:g}")
    if np.nanmin(S) < 0.0 < np.nanmax(S):
        ax.contour(X, Y, S, levels=[0.0], colors="k", linestyles="--", linewidths=1.2)
        ax.plot([], [], "k--", lw=1.2, label="s = 0 (t = 0, I = 0)")
    i, j = axes
    for k, trajectory in enumerate(data.states):
        color = "C3" if data.diverged[k] else "C0"
        ax.plot(
            trajectory[:, i], trajectory[:, j], color=color, lw=0.9, alpha=0.85, gid="trajectory"
        )
    ax.plot(starts[:, i], starts[:, j], "o", color="C1", ms=3, label="initial states")
    if data.diverged.any():
        ax.plot([], [], color="C3", lw=0.9, label=f"diverged ({int(data.diverged.sum())})")
    pad = [0.05 * (hi - lo) for lo, hi in box]
    ax.set_xlim(box[0][0] - pad[0], box[0][1] + pad[0])
    ax.set_ylim(box[1][0] - pad[1], box[1][1] + pad[1])
    ax.set_xlabel(_with_unit(names[i], STATE_UNITS.get(names[i], "")))
    ax.set_ylabel(_with_unit(names[j], STATE_UNITS.get(names[j], "")))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(
        title or f"phase portrait: {scenario.plant.name} under {controller.name}", fontsize=10
    )
    fig.tight_layout()
    return _save(fig, path)


def plot_convergence(histories, path=None, *, labels=None, title=None, ylabel="best cost"):
    """Best cost per iteration; ``histories`` is a list of (iterations,) or (seeds, iterations)
    arrays: a 2-D array is drawn as its median with the interquartile band (dark) and the
    min-max band (light)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    labels = labels or [None] * len(histories)
    for hist, label in zip(histories, labels, strict=True):
        hist = np.asarray(hist, dtype=float)
        if hist.ndim == 1:
            ax.plot(np.arange(1, hist.size + 1), hist, label=label)
        else:
            it = np.arange(1, hist.shape[1] + 1)
            median = np.median(hist, axis=0)
            (line,) = ax.plot(it, median, label=label)
            color = line.get_color()
            ax.fill_between(it, hist.min(axis=0), hist.max(axis=0), alpha=0.12, color=color)
            q25, q75 = np.percentile(hist, [25, 75], axis=0)
            ax.fill_between(it, q25, q75, alpha=0.3, color=color)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_title(title or "convergence")
    ax.grid(True, which="both", alpha=0.3)
    if any(labels):
        ax.legend()
    fig.tight_layout()
    return _save(fig, path)


def plot_pareto_front(points, objectives, path=None, *, marked=None, title=None):
    """The Pareto front of a multi-objective tune (PARETO.json's ``points``): two objectives
    as one panel (the front as a staircase through its points), three as the three pairwise
    panels. ``marked``, optional: the objectives of the scenario's own gains, drawn as a star.
    Axes are logarithmic where every value is positive and they span more than a decade."""
    objectives = list(objectives)
    values = np.asarray([[p["objectives"][k] for k in objectives] for p in points], dtype=float)
    pairs = [(0, 1)] if len(objectives) == 2 else [(0, 1), (0, 2), (1, 2)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(6.5 * len(pairs), 4.8), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        order = np.argsort(values[:, i], kind="stable")
        if len(objectives) == 2:
            ax.step(values[order, i], values[order, j], where="post", alpha=0.4, color="C0")
        ax.plot(values[:, i], values[:, j], "o", color="C0", label=f"front ({len(points)})")
        if marked is not None:
            ax.plot(
                marked[objectives[i]],
                marked[objectives[j]],
                "*",
                markersize=14,
                color="C3",
                label="scenario's gains",
            )
        for k, scale in ((i, ax.set_xscale), (j, ax.set_yscale)):
            column = values[:, k]
            if marked is not None:
                column = np.append(column, marked[objectives[k]])
            column = column[np.isfinite(column)]
            if column.size and column.min() > 0 and column.max() > 10 * column.min():
                scale("log")
        ax.set_xlabel(objectives[i])
        ax.set_ylabel(objectives[j])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle(title or "Pareto front")
    fig.tight_layout()
    return _save(fig, path)


def plot_validation(result, path=None, *, title=None, bins=40):
    """Histograms of a Monte Carlo validation (:func:`smcjax.validate`): the cost, then each
    constrained metric with its bound, the 95th percentile marked. Diverged samples (and an
    event that never occurred: +inf) cannot be binned; each panel's legend counts them."""
    panels = [("cost", np.asarray(result.cost, dtype=float), None)]
    panels += [
        (name, np.asarray(result.metrics[name], dtype=float), bound)
        for name, bound in result.constraints.items()
    ]
    columns = min(len(panels), 3)
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5.0 * columns, 3.8 * rows), squeeze=False)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    for ax, (name, values, bound) in zip(axes.ravel(), panels, strict=False):
        finite = values[np.isfinite(values)]
        left = values.size - finite.size
        label = f"{finite.size:,} samples" + (f" ({left:,} infinite, not shown)" if left else "")
        if finite.size:
            ax.hist(finite, bins=bins, color="C0", alpha=0.8, label=label)
            p95 = np.quantile(values, 0.95, method="inverted_cdf")
            if np.isfinite(p95):
                ax.axvline(p95, color="C1", linestyle="--", label=f"p95 {p95:.4g}")
        else:
            ax.text(0.5, 0.5, label, ha="center", va="center", transform=ax.transAxes)
        if bound is not None:
            ax.axvline(bound, color="C3", label=f"bound {bound:g}")
        ax.set_xlabel(name)
        ax.set_ylabel("samples")
        ax.grid(True, alpha=0.3)
        if finite.size or bound is not None:
            ax.legend(fontsize="small")
    fig.suptitle(title or f"Monte Carlo validation ({result.samples:,} samples)")
    fig.tight_layout()
    return _save(fig, path)


def _cycle_text(label, cycle):
    if cycle.frequency is None:
        return f"{label}: none"
    return (
        f"{label}: {cycle.frequency:.4g} rad/s, |s|1 = {cycle.amplitude_s:.3g}, "
        f"|u|1 = {cycle.amplitude_u:.3g}"
    )


def _fast_part(t, x, omega):
    """``(t, x - its moving mean over one period 2 pi / omega)``, the half period at each end
    cut: the cycle without the slow motion it rides on."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    n = max(1, min(t.size // 2, int(round(2 * np.pi / (omega * dt)))))
    mean = np.convolve(x, np.ones(n) / n, mode="same")
    keep = slice(n // 2 + 1, t.size - n // 2 - 1)
    return t[keep], (x - mean)[keep]


def plot_chattering(result, path=None, *, title=None, periods=8):
    """The cycle of s and u in the steady window of :func:`smcjax.chattering`'s result (each
    less its moving mean over one period: the slow motion it rides on), zoomed on the last
    ``periods`` cycles, with the predicted (dashed) and measured (dotted) first-harmonic
    amplitudes."""
    t, s, u = (np.asarray(v, dtype=float) for v in result.window)
    omega = result.simulated.frequency or result.predicted.frequency
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for ax, values, name, label in (
        (axes[0], s, "amplitude_s", "s less its slow motion"),
        (axes[1], u, "amplitude_u", "u less its slow motion"),
    ):
        times, fast = _fast_part(t, values, omega) if omega else (t, values - np.mean(values))
        ax.plot(times, fast, lw=1.0, color="C0")
        for cycle, style, color, text in (
            (result.predicted, "--", "C3", "predicted"),
            (result.simulated, ":", "C2", "simulated"),
        ):
            amplitude = getattr(cycle, name)
            if amplitude is not None:
                for sign in (1.0, -1.0):
                    ax.axhline(
                        sign * amplitude,
                        ls=style,
                        color=color,
                        lw=1.2,
                        label=f"{text} first harmonic" if sign > 0 else None,
                    )
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        if omega:
            _zoom(ax, (max(times[0], times[-1] - periods * 2 * np.pi / omega), times[-1]))
        # The amplitude lines span the axes, not the data: keep them in view.
        amplitudes = [getattr(c, name) or 0.0 for c in (result.predicted, result.simulated)]
        low, high = ax.get_ylim()
        reach = 1.05 * max(amplitudes)
        ax.set_ylim(min(low, -reach), max(high, reach))
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time t [s]")
    axes[0].set_title(
        "\n".join(
            (
                _cycle_text("predicted", result.predicted),
                _cycle_text("simulated", result.simulated),
            )
        ),
        fontsize=9,
    )
    fig.suptitle(title or f"chattering of {result.law} ({result.switching})")
    fig.tight_layout()
    return _save(fig, path)


def plot_chattering_sweep(sweep, path=None, *, title=None):
    """First-harmonic amplitude of s and chattering frequency against the actuator lag, one
    colour per sample time, from :func:`smcjax.chattering_sweep`: the prediction as lines, the
    simulation as markers (log-log; a point without a cycle is left out)."""
    lags = np.asarray(sweep.lags, dtype=float)
    fig, axes = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for ax, name, label in (
        (axes[0], "amplitude_s", "amplitude of s (first harmonic)"),
        (axes[1], "frequency", "frequency [rad/s]"),
    ):
        predicted = np.asarray(sweep.predicted[name], dtype=float)
        simulated = np.asarray(sweep.simulated[name], dtype=float)
        for j, T in enumerate(np.asarray(sweep.sample_times, dtype=float)):
            where = "continuous" if T == 0 else f"T_s = {T:g} s"
            (line,) = ax.plot(lags, predicted[:, j], "--", lw=1.2, label=f"predicted, {where}")
            ax.plot(
                lags, simulated[:, j], "o", color=line.get_color(), label=f"simulated, {where}"
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("actuator lag [s]")
    fig.suptitle(
        title
        or f"chattering of {sweep.law} ({sweep.switching}): describing function vs simulation"
    )
    fig.tight_layout()
    return _save(fig, path)


def format_cell(value) -> str:
    """A table cell: numbers to 4 significant digits, NaN/None as a dash, bools as yes/no."""
    if value is None:
        return "—"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if not np.isfinite(value):
            return "—" if np.isnan(value) else ("inf" if value > 0 else "-inf")
        return f"{value:.4g}"
    return str(value)


def plot_metric_table(columns, rows, path=None, *, title=None):
    """A table of metrics as a figure (the thesis's tables beside smcjax's numbers).

    Parameters
    ----------
    columns : header strings
    rows : sequences of cells (numbers, strings, bools, None), one per row
    """
    cells = [[format_cell(v) for v in row] for row in rows]
    width = max(6.0, 1.25 * len(columns))
    fig, ax = plt.subplots(figsize=(width, 0.3 * (len(rows) + 1) + 0.5))
    ax.axis("off")
    table = ax.table(cellText=cells, colLabels=list(columns), loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.auto_set_column_width(list(range(len(columns))))
    table.scale(1.0, 1.3)
    for (row, _), cell in table.get_celld().items():
        if row == 0:
            cell.set_facecolor("0.88")
            cell.set_text_props(weight="bold")
    ax.set_title(title or "metrics", fontsize=10)
    return _save(fig, path, bbox_inches="tight", pad_inches=0.15)
