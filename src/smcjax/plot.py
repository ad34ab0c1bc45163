"""Matplotlib figures for responses, errors, control, sliding phase portraits, convergence
curves and metric tables. Used by the CLI, ``smcjax reproduce`` and the notebooks."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

OUTPUT_UNITS = {"theta": "rad", "x1": "", "h": "cm", "x": "m"}


def _output_column(state_names):
    return "h" if "h" in state_names else ("theta" if "theta" in state_names else state_names[0])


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
    if not isinstance(solutions, list | tuple):
        solutions = [solutions]
    labels = labels or [None] * len(solutions)
    column = _output_column(state_names)
    index = list(state_names).index(column)
    unit = OUTPUT_UNITS.get(column, "")
    unit_text = f" [{unit}]" if unit else ""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for sol, label in zip(solutions, labels, strict=True):
        ts = np.asarray(sol.ts)
        axes[0].plot(ts, np.asarray(sol.states)[:, index], label=label)
        axes[1].plot(ts, np.asarray(sol.e), label=label)
        axes[2].plot(ts, np.asarray(sol.u), label=label)
    axes[0].plot(
        np.asarray(solutions[0].ts), np.asarray(solutions[0].reference), "k--", lw=1, label="y_d"
    )
    axes[0].set_ylabel(f"{column}{unit_text}")
    axes[1].set_ylabel(f"error e = y_d - y{unit_text}")
    axes[2].set_ylabel("control u")
    axes[2].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if zoom:
            ax.set_xlim(*zoom)
    axes[0].legend(loc="best")
    fig.suptitle(title or "closed-loop response")
    fig.tight_layout()
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def plot_convergence(histories, path=None, *, labels=None, title=None, ylabel="best cost"):
    """Best cost per iteration; ``histories`` is a list of (iterations,) or (seeds, iterations)
    arrays: a 2-D array is drawn as its median with the min-max band."""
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
            ax.fill_between(
                it, hist.min(axis=0), hist.max(axis=0), alpha=0.2, color=line.get_color()
            )
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_title(title or "convergence")
    ax.grid(True, which="both", alpha=0.3)
    if any(labels):
        ax.legend()
    fig.tight_layout()
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
