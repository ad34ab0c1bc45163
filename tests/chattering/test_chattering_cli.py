"""``smcjax chattering`` (docs/cli.md): the report, ``--json``, ``--plot``, the sweep, and bad
input in one line with exit status 2 before any rollout; one real process."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w
from chattering_helpers import RELAY, vdp_dict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("chattering") / "vdp_st_lag.toml"
    path.write_text(tomli_w.dumps(vdp_dict()))
    return path


def test_the_report(cli, scenario_file, super_twisting_result):
    run = cli("chattering", scenario_file, "--quiet")
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0].startswith("super_twisting: k1 |s|^0.5 sign(s) + k2 int sign(s), behind lag")
    predicted = next(line for line in lines if line.startswith("predicted")).split()
    simulated = next(line for line in lines if line.startswith("simulated")).split()
    assert float(predicted[1]) == pytest.approx(super_twisting_result.predicted.frequency, 1e-5)
    assert float(simulated[1]) == pytest.approx(super_twisting_result.simulated.frequency, 1e-5)
    assert run.stderr == ""


def test_json_and_plot(cli, scenario_file, tmp_path, super_twisting_result):
    figure = tmp_path / "chattering.png"
    run = cli("chattering", scenario_file, "--json", "--quiet", "--plot", figure)
    assert run.returncode == 0, run.stderr
    document = json.loads(run.stdout)
    assert document == json.loads(json.dumps(super_twisting_result.to_dict()))
    assert figure.stat().st_size > 10_000


def test_the_sweep(cli, scenario_file, tmp_path):
    figure = tmp_path / "sweep.png"
    run = cli(
        "chattering",
        scenario_file,
        "--sweep-lags",
        "0.005,0.01",
        "--sweep-sample-times",
        "0,0.001",
        "--json",
        "--quiet",
        "--plot",
        figure,
    )
    assert run.returncode == 0, run.stderr
    sweep = json.loads(run.stdout)["sweep"]
    assert sweep["lags"] == [0.005, 0.01] and sweep["sample_times"] == [0.0, 0.001]
    assert len(sweep["predicted"]["frequency"]) == 2
    assert len(sweep["simulated"]["amplitude_u"][0]) == 2
    assert figure.stat().st_size > 10_000


def test_a_scenario_without_a_lag_sweeps_the_lags_given(cli, tmp_path, scenario_file):
    """No [actuator]: --sweep-lags still sweeps, and the single prediction is the first
    swept lag's (said on stderr), the same as the scenario with that lag."""
    path = tmp_path / "no_lag.toml"
    path.write_text(tomli_w.dumps(vdp_dict(lag=None)))
    run = cli("chattering", path, "--sweep-lags", "0.01,0.02", "--json", "--quiet")
    assert run.returncode == 0, run.stderr
    assert "no [actuator]; its prediction is at the first swept lag, 0.01 s" in run.stderr
    lagged = cli("chattering", scenario_file, "--json", "--quiet")
    assert json.loads(run.stdout)["predicted"] == json.loads(lagged.stdout)["predicted"]
    assert json.loads(run.stdout)["sweep"]["lags"] == [0.01, 0.02]


def test_a_relay_behind_a_single_lag_is_said_to_have_no_cycle(cli, tmp_path):
    path = tmp_path / "relay.toml"
    path.write_text(tomli_w.dumps(vdp_dict(RELAY)))
    run = cli("chattering", path, "--quiet")
    assert run.returncode == 0, run.stderr
    line = next(line for line in run.stdout.splitlines() if line.startswith("predicted"))
    assert "none: no finite-frequency limit cycle" in line


def bad_cases():
    law = st.sampled_from(["pid", "none"]).map(
        lambda name: (
            vdp_dict(
                {"name": name, "gains": {"Kp": 1.0, "Ki": 0.0, "Kd": 1.0} if name == "pid" else {}}
            ),
            [],
        )
    )
    uncaused = st.just((vdp_dict(lag=None), []))
    start = st.sampled_from(["-1", "1.0", "5", "nan", "soon"]).map(
        lambda value: (vdp_dict(), ["--start", value])
    )
    lags = st.sampled_from(["0.0001", "x", "-0.01", "0.01,,0.02", "inf"]).map(
        lambda value: (vdp_dict(), ["--sweep-lags", value])
    )
    sample_times = st.sampled_from(["0.0007", "-1", "zero"]).map(
        lambda value: (vdp_dict(), ["--sweep-sample-times", value])
    )
    return st.one_of(law, uncaused, start, lags, sample_times)


@given(case=bad_cases())
@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_bad_input_is_one_line_and_exit_2(cli, tmp_path, case):
    data, extra = case
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    run = cli("chattering", path, "--quiet", *extra)
    assert run.returncode == 2
    assert run.stdout == ""
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert "error" in run.stderr and "Traceback" not in run.stderr


def test_the_command_in_a_process_of_its_own(scenario_file, super_twisting_result):
    completed = subprocess.run(
        [sys.executable, "-m", "smcjax", "chattering", str(scenario_file), "--json", "--quiet"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src")},
        timeout=300,
    )
    assert completed.returncode == 0, completed.stderr
    document = json.loads(completed.stdout)
    assert document["predicted"]["frequency"] == pytest.approx(
        super_twisting_result.predicted.frequency, rel=1e-12
    )
    assert document["simulated"]["frequency"] == pytest.approx(
        super_twisting_result.simulated.frequency, rel=1e-9
    )
