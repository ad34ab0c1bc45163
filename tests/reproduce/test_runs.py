"""Unit tests of the reproduction's bookkeeping: trace measures, parameter corners, the report
tables, and the example scenarios against the laws' stated gains (no rollouts)."""

import io
import math
from pathlib import Path

import numpy as np
import pytest

import smcjax as sj
from smcjax._reproduce import laws
from smcjax._reproduce.context import Progress
from smcjax._reproduce.report import Section, Table, json_value
from smcjax._reproduce.runs import (
    Run,
    variation_corners,
    window_overshoot,
    window_settling_time,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run_with_error(ts, e, reference=None):
    reference = np.zeros_like(ts) if reference is None else reference
    return Run(
        gains={},
        ts=ts,
        states=(reference - e)[:, None],
        u=np.zeros_like(ts),
        e=e,
        s=e,
        reference=reference,
        metrics={},
        state_names=("theta",),
        cost=0.0,
    )


def test_window_settling_time():
    ts = np.arange(0, 3.001, 0.01)
    e = np.where(ts < 0.5, 1.0, 0.001)
    e = np.where((ts >= 1.0) & (ts < 1.2), 0.5, e)
    run = run_with_error(ts, e)
    assert window_settling_time(run, 0.0, 1.0, 0.02, 1.0) == pytest.approx(0.5)
    assert window_settling_time(run, 1.0, 3.01, 0.02, 1.0) == pytest.approx(0.2)
    assert window_settling_time(run, 1.5, 3.01, 0.02, 1.0) == 0.0
    never = run_with_error(ts, np.ones_like(ts))
    assert math.isnan(window_settling_time(never, 0.0, 3.01, 0.02, 1.0))


def test_window_overshoot_in_the_direction_of_travel():
    ts = np.linspace(0, 1, 101)
    y = 0.1 * np.cos(8 * ts) * np.exp(-ts)  # from 0.1 towards 0, swinging below
    run = run_with_error(ts, -y)
    overshoot = window_overshoot(run, 0.0, 1.01, y0=0.1, y_final=0.0)
    assert overshoot == pytest.approx(-y.min())
    assert window_overshoot(run, 0.0, 0.1, y0=0.1, y_final=0.0) == 0.0


def test_variation_corners():
    corners = variation_corners("inverted_pendulum", all_corners=True)
    assert len(corners) == 16
    assert {tuple(sorted(c)) for c in corners} == {("I", "M", "l", "m")}
    assert {v for c in corners for v in c.values()} == {0.9, 1.1}
    assert variation_corners("van_der_pol", all_corners=False) == [
        {"a": 0.9, "mu": 0.9, "b": 0.9},
        {"a": 1.1, "mu": 1.1, "b": 1.1},
    ]


def test_table_markdown_escapes_pipes_and_marks_thesis_rows():
    table = Table("T", ["law", "max |u| [N]", "ok"], [])
    table.add("a", 0.5, None, thesis=True)
    table.add("b", float("nan"), True)
    text = table.to_markdown()
    assert "max \\|u\\| [N]" in text
    assert "| a | 0.5 | — |" in text and "| b | — | yes |" in text
    with pytest.raises(ValueError):
        table.add("too", "few")
    data = table.to_json()
    assert data["thesis_rows"] == [0]
    assert data["rows"][1] == ["b", None, True]


def test_json_value():
    assert json_value({"a": np.float64(1.5), "b": [np.inf, np.int32(2)], "c": np.bool_(True)}) == {
        "a": 1.5,
        "b": [None, 2],
        "c": True,
    }


def test_section_markdown_order():
    section = Section("k", "Title")
    section.text("first")
    section.table(Table("T", ["x"], [[1.0]]))
    section.figure("f.png", "caption")
    text = section.to_markdown()
    assert text.index("first") < text.index("**T**") < text.index("figures/f.png")
    assert section.to_json()["figures"] == ["f.png"]


def test_progress_bar_lines():
    stream = io.StringIO()
    progress = Progress(3, stream=stream)
    for label in ("a", "b", "c"):
        progress.advance(label)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3 and lines[-1].startswith("[" + "#" * 28 + "] 3/3")


@pytest.mark.parametrize(
    ("file", "law"),
    [
        ("pendulum_stabilisation.toml", laws.PID_SMC),
        ("pendulum_swing_up.toml", laws.PID_SMC),
        ("cart_pole_swing_up.toml", laws.PID_SMC),
        ("chapter4_swing_up.toml", laws.PI_2SMC_PD),
        ("chapter4_tracking.toml", laws.PI_2SMC_PD),
        ("conical_tank_leak.toml", laws.PI_SMC),
        ("van_der_pol_tracking.toml", laws.VAN_DER_POL_PID_SMC),
    ],
)
def test_example_scenarios_carry_the_stated_gains(file, law):
    scenario = sj.load_scenario(EXAMPLES / file)
    assert scenario.controller.name == law.name
    assert scenario.controller.gains == law.gains
    assert scenario.tuning.bounds
    if law.bounds is not None:
        assert {k: list(v) for k, v in scenario.tuning.bounds.items()} == law.bounds
    for key, value in law.settings.items():
        assert scenario.controller.settings[key] == value
