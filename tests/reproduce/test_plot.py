"""Unit tests of ``smcjax.plot`` on synthetic rollouts (no simulation, no JAX)."""

from types import SimpleNamespace

import numpy as np
import pytest

from smcjax import plot

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def fake_rollout(scale=1.0, n=201, states=2):
    ts = np.linspace(0.0, 2.0, n)
    theta = scale * np.exp(-3.0 * ts)
    columns = [theta, np.gradient(theta, ts)] + [ts] * (states - 2)
    return SimpleNamespace(
        ts=ts,
        states=np.stack(columns, axis=1),
        u=np.sin(5 * ts),
        e=-theta,
        s=-2.0 * theta,
        reference=np.zeros_like(ts),
    )


def written(path):
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    return True


def test_plot_signals_labels_every_panel_with_units(tmp_path):
    runs = [fake_rollout(), fake_rollout(0.5)]
    fig = plot.plot_signals(
        runs,
        ("theta", "omega"),
        ("output", "error", "control", "omega"),
        tmp_path / "signals.png",
        labels=["a", "b"],
        title="title",
        zoom=(0.0, 1.0),
        events=[(0.5, "pulse")],
    )
    assert written(tmp_path / "signals.png")
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert ylabels == [
        "output theta [rad]",
        "error e = y_d - y [rad]",
        "control u [N]",
        "omega [rad/s]",
    ]
    assert fig.axes[-1].get_xlabel() == "time t [s]"
    assert fig.axes[0].get_xlim() == (0.0, 1.0)
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["a", "b", "reference y_d"]
    assert fig._suptitle.get_text() == "title"


def test_tank_units_and_unknown_signal():
    fig = plot.plot_signals(fake_rollout(states=2), ("h", "x2"), ("output", "control"))
    assert [ax.get_ylabel() for ax in fig.axes] == ["output h [cm]", "control u [cm^3/s]"]
    with pytest.raises(ValueError, match="unknown signal 'speed'"):
        plot.plot_signals(fake_rollout(), ("theta", "omega"), ("speed",))


def test_plot_response_keeps_its_signature(tmp_path):
    fig = plot.plot_response(
        fake_rollout(),
        ("theta", "omega"),
        tmp_path / "r.png",
        labels=["x"],
        title="t",
        zoom=(0, 1),
    )
    assert written(tmp_path / "r.png")
    assert len(fig.axes) == 3


def test_phase_portrait_one_panel_per_rollout(tmp_path):
    runs = [fake_rollout(), fake_rollout(2.0), fake_rollout(0.1), fake_rollout(3.0)]
    fig = plot.plot_phase_portrait(
        runs, tmp_path / "phase.png", labels=list("abcd"), boundaries=[0.05, None, 0.1, 0.2]
    )
    assert written(tmp_path / "phase.png")
    visible = [ax for ax in fig.axes if ax.axison]
    assert len(visible) == 4
    assert all(ax.get_xlabel() == "sliding variable s" for ax in visible)
    assert [ax.get_title() for ax in visible] == list("abcd")


def test_surface_rate_is_the_derivative():
    run = fake_rollout(n=2001)
    rate = plot.surface_rate(run)
    expected = 6.0 * np.exp(-3.0 * run.ts)  # s = -2 exp(-3 t)
    assert np.max(np.abs(rate[1:-1] - expected[1:-1])) < 1e-3


def test_convergence_median_and_spread(tmp_path):
    rng = np.random.default_rng(0)
    histories = np.minimum.accumulate(rng.uniform(1, 2, (5, 30)), axis=1)
    fig = plot.plot_convergence(
        [histories, histories[0]], tmp_path / "c.png", labels=["seeds", "one"], ylabel="ISE"
    )
    assert written(tmp_path / "c.png")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "ISE"
    assert np.allclose(ax.get_lines()[0].get_ydata(), np.median(histories, axis=0))
    assert len(ax.collections) == 2  # the IQR and the min-max bands


def test_metric_table_and_cells(tmp_path):
    fig = plot.plot_metric_table(
        ["law", "rise [s]", "ok"],
        [["a", 0.123456, True], ["b", float("nan"), None]],
        tmp_path / "t.png",
        title="T",
    )
    assert written(tmp_path / "t.png")
    assert fig.axes[0].get_title() == "T"
    assert [plot.format_cell(v) for v in (0.123456, float("nan"), None, False, 3, "x")] == [
        "0.1235",
        "—",
        "—",
        "no",
        "3",
        "x",
    ]
    assert plot.format_cell(float("inf")) == "inf"
