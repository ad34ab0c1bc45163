"""``smcjax identify`` end to end on a ``tank run`` log, on the shipped user plant beside its
scenario, and its refusals (exit status 2, one line, no traceback, earlier outputs intact).

The good run identifies the rig of ``smcjax tank run --io sim`` with a leak open from t = 0
(outflow (55 + 11) sqrt(h)) through a real ``python -m smcjax`` process; the others call the
same entry point in-process.
"""

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from identify_logs import MOTOR_TRUTH, motor_log, tank_log, tank_scenario, write_csv

import smcjax as sj
from smcjax._cli.main import main

ROOT = Path(__file__).resolve().parents[2]
TANK_TOML = """\
[plant]
name = "conical_tank"
params = { F_in_max = 416.667 }

[controller]
name = "pi_smc"
gains = { Kp = 10.0, Ki = 2.0, k = 5.0, ksc = 1.5 }
boundary = 0.5

[reference]
kind = "constant"
value = 30.0

[simulation]
t1 = 60.0
dt = 0.02
x0 = [10.0]
mode = "sampled"
sample_time = 0.1
"""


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
def scenario_file(tmp_path):
    path = tmp_path / "tank.toml"
    path.write_text(TANK_TOML)
    return path


@pytest.mark.slow
def test_identify_a_tank_run_log(tmp_path, scenario_file):
    gains = tmp_path / "GAINS.json"
    scenario = sj.scenario_from_dict(tank_scenario(x0=10.0))
    gains.write_text(
        json.dumps(
            {
                "schema": "smcjax.gains/1",
                "controller": "pi_smc",
                "gains": scenario.controller.gains,
                "scenario": scenario.replace(t1=60.0).to_dict(),
            }
        )
    )
    run = smcjax(
        "tank", "run", "--gains", gains, "--speed", "50", "--leak-at", "0", "--leak", "11",
        "--valve-tau", "0", "--log", "run.csv", cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    done = smcjax(
        "identify", scenario_file, "--log", "run.csv", "--fit", "discharge",
        "--out", "FITTED.toml", "--plot", "fit.png", "--json", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    document = json.loads(lines[-1])
    assert list(document) == ["params", "stderr", "correlation", "rmse", "iterations", "quality"]
    assert document["params"]["discharge"] == pytest.approx(66.0, rel=0.01)
    assert document["stderr"]["discharge"] > 0
    assert document["correlation"] == {"discharge": {"discharge": pytest.approx(1.0)}}
    # The rig's 12-bit converters and valve are not in the model: whether its residuals pass
    # as white noise varies with the run's timing. A poor fit is one warning line, exit 0.
    quality = document["quality"]
    warnings = [line for line in done.stderr.splitlines() if line.startswith("smcjax: ")]
    assert len(warnings) == int(quality["poor"])
    assert all(problem in warnings[0] for problem in quality["problems"])
    assert "a tank run log" in done.stdout
    fitted = sj.load_scenario(tmp_path / "FITTED.toml")
    assert fitted.plant.params["discharge"] == document["params"]["discharge"]
    assert fitted.plant.params["F_in_max"] == 416.667
    assert (tmp_path / "fit.png").stat().st_size > 0


def _write_log(tmp_path):
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    write_csv(tmp_path / "log.csv", {"time": t, "q": u, "level": y})
    return ["--log", str(tmp_path / "log.csv"), "--time", "time", "--input", "q"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--fit", "R", "--bounds", "R=1"], "expected NAME=LO:HI"),
        (["--fit", "R", "--bounds", "R=30:10"], "need finite LO < HI"),
        (["--fit", "R", "--bounds", "R=1:30", "--bounds", "R=2:30"], "given twice"),
        (["--fit", "Radius"], "unknown conical_tank parameter 'Radius'"),
        (["--fit", "R", "--log-scale", "H"], "not fitted"),
        (["--fit", "R", "--max-steps", "0"], "--max-steps must be at least 1"),
        (["--fit", "R", "--output", "lvl"], "no output column 'lvl'"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, scenario_file, capsys, extra, message):
    out = tmp_path / "FITTED.toml"
    out.write_text("earlier output\n")
    args = ["identify", str(scenario_file), *_write_log(tmp_path), "--out", str(out)]
    if "--output" not in extra:
        args += ["--output", "level"]
    assert main([*args, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert out.read_text() == "earlier output\n"


def test_a_fit_that_does_not_converge_writes_nothing(tmp_path, scenario_file, capsys):
    out = tmp_path / "FITTED.toml"
    out.write_text("earlier output\n")
    args = [*_write_log(tmp_path), "--output", "level", "--fit", "R,discharge"]
    plot = str(tmp_path / "fit.png")
    code = main(
        ["identify", str(scenario_file), *args, "--max-steps", "1", "--out", str(out),
         "--plot", plot]
    )  # fmt: skip
    assert code == 2
    *progress, error = capsys.readouterr().err.splitlines()
    assert all(line.startswith("identify: ") for line in progress)  # every few seconds of a fit
    assert "did not converge" in error and error.startswith("smcjax: ")
    assert out.read_text() == "earlier output\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FITTED.toml", "log.csv", "tank.toml"]


@settings(
    max_examples=12,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.sampled_from(["0", "-0.02", "nan", "inf", "-inf", "1e-400"]))
def test_a_bad_noise_level_exits_2(tmp_path_factory, capsys, noise):
    folder = tmp_path_factory.mktemp("noise")
    (folder / "tank.toml").write_text(TANK_TOML)
    args = [*_write_log(folder), "--output", "level", "--fit", "R", f"--noise={noise}"]
    assert main(["identify", str(folder / "tank.toml"), *args, "--out", "F.toml"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--noise must be a positive number" in err


def test_the_shipped_user_plant_is_identified_beside_its_scenario(tmp_path, capsys):
    """examples/dc_motor_user_plant.toml names "dc_motor:plant" (examples/dc_motor.py): the
    fit, FITTED.toml's check and the note that FITTED.toml, written elsewhere, needs that
    folder on sys.path. The log is the arm's angle under voltage steps (SciPy)."""
    t, u, y = motor_log(seed=1)
    write_csv(tmp_path / "arm.csv", {"time": t, "volts": u, "angle": y})
    scenario = ROOT / "examples" / "dc_motor_user_plant.toml"
    out = tmp_path / "FITTED.toml"
    code = main(
        ["identify", str(scenario), "--log", str(tmp_path / "arm.csv"), "--time", "time",
         "--input", "volts", "--output", "angle", "--fit", "J,b", "--out", str(out), "--json",
         "--quiet"]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err == ""  # a right model: no warning
    document = json.loads(captured.out.splitlines()[-1])
    for name, truth in MOTOR_TRUTH.items():
        value, error = document["params"][name], document["stderr"][name]
        assert abs(value - truth) < 3.5 * error
    assert "note: FITTED.toml names 'dc_motor:plant'" in captured.out
    fitted = sj.scenario_from_dict(tomllib.loads(out.read_text()), source=str(scenario))
    assert fitted.plant.params == {"J": document["params"]["J"], "b": document["params"]["b"]}
