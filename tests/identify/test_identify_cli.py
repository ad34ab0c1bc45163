"""``smcjax identify`` end to end on a ``tank run`` log, and its refusals (exit status 2,
one line, no traceback, earlier outputs intact).

The good run identifies the rig of ``smcjax tank run --io sim`` with a leak open from t = 0
(outflow (55 + 11) sqrt(h)) through a real ``python -m smcjax`` process; the refusals call
the same entry point in-process.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from identify_logs import tank_log, tank_scenario, write_csv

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
    assert list(document) == ["params", "stderr", "correlation", "rmse", "iterations"]
    assert document["params"]["discharge"] == pytest.approx(66.0, rel=0.01)
    assert document["stderr"]["discharge"] > 0
    assert document["correlation"] == {"discharge": {"discharge": pytest.approx(1.0)}}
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
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did not converge" in err and "Traceback" not in err
    assert out.read_text() == "earlier output\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FITTED.toml", "log.csv", "tank.toml"]
