"""``smcjax refine`` end to end, and its refusals (exit status 2, one line, no traceback).

The good run refines the same scenario with the same settings as
``test_refine.py::test_refinement_reduces_the_cost_of_perturbed_thesis_gains``, so its
compilation comes from the XLA cache. That run is this module's one real ``python -m smcjax``
process; the refusals call the same entry point in-process (conftest's ``cli``).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import smcjax as sj
from smcjax._cli.main import main

ROOT = Path(__file__).resolve().parents[2]
PERTURBED = {"Kp": 40.0, "Ki": 3.0, "Kd": 1.6, "k": 12.0, "ksc": 4.0}


def smcjax(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "smcjax", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
        timeout=300,
    )


@pytest.fixture()
def gains_file(tmp_path):
    scenario = sj.load_scenario(ROOT / "examples" / "van_der_pol_tracking.toml").replace(
        t1=1.0, gains=PERTURBED
    )
    document = {
        "schema": "smcjax.gains/1",
        "scenario": scenario.to_dict(),
        "controller": "pid_smc",
        "gains": PERTURBED,
        "algorithm": "mpso",
    }
    path = tmp_path / "GAINS.json"
    path.write_text(json.dumps(document))
    return path


def _one_line_error(stderr, fragment):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smcjax: error: "), stderr
    assert fragment in lines[0] and "Traceback" not in stderr


def test_refine_writes_a_gains_document_with_its_refinement(gains_file, tmp_path):
    done = smcjax("refine", gains_file, "--steps", 40, "--out", "REFINED.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    refined = json.loads((tmp_path / "REFINED.json").read_text())
    assert refined["schema"] == "smcjax.gains/1" and refined["algorithm"] == "mpso"
    step = refined["refinement"]
    assert step["steps"] == 40 and len(step["history"]) == 41
    assert step["final_cost"] < 0.7 * step["start_cost"] and refined["cost"] == step["final_cost"]
    assert step["start_gains"] == PERTURBED and refined["gains"] != PERTURBED
    bounds = refined["scenario"]["tuning"]["bounds"]
    assert all(lo <= refined["gains"][n] <= hi for n, (lo, hi) in bounds.items())
    assert "REFINED.json" in done.stdout and "->" in done.stdout


def test_a_bad_optimizer_exits_2(gains_file, tmp_path, cli):
    done = cli("refine", gains_file, "--out", "R.json", "--optimizer", "newton", cwd=tmp_path)
    assert done.returncode == 2
    _one_line_error(done.stderr, "unknown optimizer 'newton'; valid: adam, adamw, nadam")
    assert not (tmp_path / "R.json").exists()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--lr", "-0.1"], "learning rate must be a positive number"),
        (["--lr", "0"], "learning rate must be a positive number"),
        (["--steps", "0"], "steps must be a whole number >= 1"),
        (["--steps", "-3"], "steps must be a whole number >= 1"),
        (["--gradient", "sideways"], "unknown gradient mode 'sideways'"),
        (["--robust", "--devices", "640"], "--devices 640 asks for more devices than the"),
        (["--devices", "0"], "devices must be 'auto' or a positive whole number, got 0"),
        (["--devices", "two"], "devices must be 'auto' or a positive whole number, got 'two'"),
        (["--robust"], "the scenario has no [robust] table"),
    ],
)
def test_bad_settings_exit_2(gains_file, tmp_path, cli, args, fragment):
    done = cli("refine", gains_file, "--out", tmp_path / "R.json", *args)
    assert done.returncode == 2
    _one_line_error(done.stderr, fragment)


def test_bad_gains_files_exit_2(gains_file, tmp_path, cli):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"schema": "smcjax.trace/1", "gains": PERTURBED}))
    done = cli("refine", other, "--out", "R.json", cwd=tmp_path)
    assert done.returncode == 2
    _one_line_error(done.stderr, "has schema 'smcjax.trace/1'; expected 'smcjax.gains/1'")

    without_scenario = tmp_path / "bare.json"
    without_scenario.write_text(json.dumps({"schema": "smcjax.gains/1", "gains": PERTURBED}))
    missing = tmp_path / "missing.json"
    outside = json.loads(gains_file.read_text())
    outside["gains"] = {**PERTURBED, "Kp": 1000.0}
    (tmp_path / "outside.json").write_text(json.dumps(outside))
    for path, fragment in (
        (without_scenario, "has no 'scenario'"),
        (missing, "cannot read gains file"),
        (tmp_path / "outside.json", "start gain Kp = 1000 lies outside its [tuning] bounds"),
    ):
        done = cli("refine", path, "--out", tmp_path / "R.json")
        assert done.returncode == 2
        _one_line_error(done.stderr, fragment)
    done = cli("refine", gains_file, "--out", "x.json", "--devices", "2", cwd=tmp_path)
    assert done.returncode == 2
    _one_line_error(done.stderr, "--devices shards the --robust grid")


def test_refine_json_is_the_result_on_stdout_alone(gains_file, tmp_path, capsys):
    """``--json``: one JSON object on stdout (the refined gains and costs as REFINED.json
    has them, the objective's name, the ISE, the gains on their bounds), nothing else; no
    progress for a run this short."""
    out_file = tmp_path / "REFINED.json"
    rc = main(["refine", str(gains_file), "--steps", "40", "--out", str(out_file), "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert captured.err == "" and len(captured.out.splitlines()) == 1
    report = json.loads(captured.out)
    refined = json.loads(out_file.read_text())
    assert report["gains"] == refined["gains"] and report["cost"] == refined["cost"]
    assert report["start_cost"] == refined["refinement"]["start_cost"]
    assert report["start_gains"] == PERTURBED and report["improved"] is True
    assert report["objective"] == "ise" and report["ise"] == report["cost"]
    assert report["at_bounds"] == [] and report["steps"] == 40
