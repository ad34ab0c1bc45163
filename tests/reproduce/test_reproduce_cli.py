"""``smcjax reproduce --quick`` end to end, as a user runs it: the ``smcjax`` command of the
wheel installed outside the checkout (conftest's ``installed_smcjax``), which must find its
scenarios in the package.

One quick run (module fixture) writes the report into a temporary folder; the tests then read
``report.md``, ``results.json`` and ``figures/``.
"""

import json
import math
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CASES = (
    "stabilisation",
    "swing_up",
    "van_der_pol",
    "chapter4",
    "robustness",
    "tank",
    "convergence",
    "chattering",
    "lyapunov",
)
SCENARIOS = (
    "pendulum_stabilisation.toml",
    "pendulum_swing_up.toml",
    "cart_pole_swing_up.toml",
    "van_der_pol_tracking.toml",
    "chapter4_swing_up.toml",
    "chapter4_tracking.toml",
    "conical_tank_leak.toml",
)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# One quick run for the whole module: the suite's longest single process.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory, installed_smcjax):
    out = tmp_path_factory.mktemp("reproduction")
    completed = subprocess.run(
        [installed_smcjax.command, "reproduce", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=installed_smcjax.cwd,
        env={**installed_smcjax.env, "PYTHONHASHSEED": "0"},
        timeout=1200,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    return out, completed


@pytest.fixture(scope="module")
def results(quick_run):
    return json.loads((quick_run[0] / "results.json").read_text())


def _table(results, case, title_start):
    for table in results["cases"][case]["tables"]:
        if table["title"].startswith(title_start):
            return table
    raise AssertionError(f"no table {title_start!r} in {case}")


def _rows(table, first_cell):
    return [row for row in table["rows"] if row[0] == first_cell]


def test_writes_report_results_and_figures(quick_run):
    out, completed = quick_run
    assert (out / "report.md").stat().st_size > 10_000
    assert (out / "results.json").exists()
    figures = sorted((out / "figures").glob("*.png"))
    assert 15 <= len(figures) <= 25
    for figure in figures:
        assert figure.read_bytes()[:8] == PNG_SIGNATURE
    # the progress bar went to stderr, one line per step when not a terminal
    assert "] " in completed.stderr and "Lyapunov" in completed.stderr
    assert "wrote" in completed.stdout


def test_every_case_and_every_figure_is_reported(quick_run, results):
    out, _ = quick_run
    assert results["schema"] == "smcjax.reproduction/1"
    assert results["quick"] is True
    assert tuple(results["cases"]) == CASES
    report = (out / "report.md").read_text()
    for case in results["cases"].values():
        assert case["title"] in report
        assert case["tables"]
        for figure in case["figures"]:
            assert (out / "figures" / figure).exists()
            assert f"figures/{figure}" in report
    for scenario in SCENARIOS:
        assert f"examples/{scenario}" in report


def test_no_machine_paths_in_the_output(quick_run, installed_smcjax):
    out, _ = quick_run
    for name in ("report.md", "results.json"):
        text = (out / name).read_text()
        assert str(out) not in text
        assert str(ROOT) not in text
        assert str(installed_smcjax.target) not in text


def test_table_3_1_has_the_thesis_beside_smcjax(results):
    table = _table(results, "stabilisation", "Table 3.1")
    columns = table["columns"]
    rise, settle = columns.index("rise time [s]"), columns.index("settling time [s]")
    thesis = {table["rows"][i][0]: table["rows"][i] for i in table["thesis_rows"]}
    assert {k: (v[rise], v[settle]) for k, v in thesis.items()} == {
        "1-SMC": (0.35, 0.55),
        "PID-SMC (eq.)": (0.1, 0.125),
        "proposed PID-SMC": (0.02, 0.02),
    }
    for row in _rows(table, "proposed PID-SMC"):
        if row[1].startswith("smcjax"):
            assert math.isfinite(row[rise]) and math.isfinite(row[settle])
    for law in ("PID", "1-SMC", "PID-SMC (eq.)", "proposed PID-SMC"):
        smcjax_rows = [r for r in _rows(table, law) if r[1].startswith("smcjax")]
        assert len(smcjax_rows) == 3  # stated, MPSO, stated without the limit
        assert all(math.isfinite(r[columns.index("ISE [rad^2 s]")]) for r in smcjax_rows)


def test_table_4_1_measures_the_singularity(results):
    table = _table(results, "chapter4", "Table 4.1")
    columns = table["columns"]
    singular = columns.index("singularity: crosses G = 0")
    thesis = [table["rows"][i] for i in table["thesis_rows"]]
    assert [(r[0], r[2], r[3], r[4], r[singular]) for r in thesis] == [
        ("1-SMC", 0.35, 0.0, 0.47, True),
        ("PI-2SMC", 0.05, 0.43, 0.07, True),
        ("PI-2SMC + PD-SMC", 0.05, 0.0, 0.07, False),
    ]
    measured = [r for r in table["rows"] if r[1].startswith("smcjax")]
    assert len(measured) == 9
    # every swing-up from hanging passes theta = pi/2, where G = 0
    assert all(r[singular] is True for r in measured)
    assert all(isinstance(r[columns.index("u at limit there")], bool) for r in measured)
    assert all(r[columns.index("min |G| [rad/(s^2 N)]")] < 0.1 for r in measured)


def test_tank_states_feasibility_and_the_thesis_settling_time(results):
    case = results["cases"]["tank"]
    feasibility = case["data"]["feasibility"]
    assert feasibility["holdable_without_leak"] == pytest.approx(57.39, abs=0.01)
    assert feasibility["holdable_with_leak"] == pytest.approx(35.43, abs=0.01)
    assert "cannot be held" in feasibility["table_5_1_refusal"]
    table = _table(results, "tank", "Level control")
    thesis = [table["rows"][i] for i in table["thesis_rows"]]
    assert thesis[0][1] == 29.0
    stated = _rows(table, "smcjax, stated")[0]
    assert math.isfinite(stated[1]) and stated[1] > 0


def test_convergence_is_monotone_and_finite(results):
    summary = results["cases"]["convergence"]["data"]["summary"]
    assert set(summary) == {"mpso", "pso"}
    for algorithm in summary.values():
        history = algorithm["history_median"]
        assert all(math.isfinite(v) for v in history)
        assert all(b <= a for a, b in zip(history, history[1:], strict=False))
        assert algorithm["final_min"] <= algorithm["final_median"] <= algorithm["final_max"]
        assert algorithm["seeds"] == [0, 1, 2]


def test_robustness_and_lyapunov_cover_every_compared_loop(results):
    rows = results["cases"]["robustness"]["data"]["summary"]
    assert len(rows) == 2 * 17  # 17 loops x (stated, MPSO)
    assert all(r["corners"] == 2 for r in rows)
    assert all(math.isfinite(r["ise_nominal"]) and math.isfinite(r["ise_worst"]) for r in rows)
    fractions = results["cases"]["lyapunov"]["data"]["fractions"]
    assert len(fractions) == 16  # the PID baseline has no sliding surface
    for row in fractions:
        for key in ("stated", "MPSO", "ideal"):
            assert 0.0 <= row[key] <= 1.0


def test_chattering_compares_the_switching_functions(results):
    measures = results["cases"]["chattering"]["data"]["measures"]
    assert len(measures) == 20
    assert all(math.isfinite(m["chattering"]) and m["chattering"] >= 0 for m in measures.values())
    # The laws beyond the thesis are there and marked; super-twisting's u is continuous
    # (small steps) where the sign-switching PID-SMC's jumps, and so is the same PID-SMC's
    # with its sign discretised implicitly.
    beyond = [k for k in measures if "beyond the thesis" in k]
    assert len(beyond) == 13
    sta = next(measures[k] for k in beyond if k.startswith("super-twisting"))
    switching = next(
        m
        for k, m in measures.items()
        if k.startswith("PID-SMC, sign, alpha = 0") and "implicit" not in k
    )
    assert sta["largest_step"] < 0.1 * switching["largest_step"]
    implicit = next(measures[k] for k in beyond if "implicit" in k)
    assert implicit["sliding_chattering"] < 0.01 * switching["sliding_chattering"]
    # The higher-order laws hold the angle error itself, to O(T^2) at T = 1 ms (measured:
    # 3.5e-5 and 2.2e-6 rad); hosm of order 2 is the quasi-continuous law.
    twisting, qc, hosm = (
        next(m for k, m in measures.items() if k.startswith(name))
        for name in ("twisting", "quasi-continuous 2-SMC", "quasi-continuous HOSM")
    )
    for law in (twisting, qc):
        assert law["steady_state_error"] < 1e-4
    assert hosm == pytest.approx(qc, rel=1e-9)


def test_progress_counts_up_to_a_total_fixed_at_the_start(quick_run, results):
    """One line per step off a terminal: 1/N, 2/N, ..., N/N with the same N throughout, the
    N that ``progress_steps`` gives before the run (the robustness case's steps, one per
    compared loop, counted in advance)."""
    from smcjax._reproduce import RUN_ORDER, progress_steps, robustness

    _, completed = quick_run
    counts = [
        tuple(map(int, match.groups()))
        for match in re.finditer(r"\] (\d+)/(\d+) ", completed.stderr)
    ]
    total = progress_steps()
    assert counts == [(done, total) for done in range(1, total + 1)]
    loops = len(results["cases"]["robustness"]["data"]["summary"]) // 2
    own = sum(case.STEPS for case in RUN_ORDER if case is not robustness)
    assert total == own + loops  # the loops the robustness case found are those counted
