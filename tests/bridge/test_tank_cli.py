"""``smcjax tank run`` as a user runs it: a subprocess against the sim, sped up."""

from __future__ import annotations

import contextlib
import io
import json
import signal
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tank_helpers import free_port, gains_document, log_rows, run_cli, start_cli


def read_log(path) -> np.ndarray:
    return np.atleast_1d(
        np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    )


@pytest.mark.parametrize("command", [["tank"], ["tank", "run"], ["tank", "serve"]])
def test_help(command):
    done = run_cli(*command, "--help")
    assert done.returncode == 0 and "usage:" in done.stdout


def test_a_sped_up_run_settles_and_recovers_from_the_leak(gains_file, tmp_path):
    log = tmp_path / "run.csv"
    done = run_cli(
        "tank", "run", "--gains", gains_file(), "--setpoint", "30", "--duration", "100",
        "--speed", "20", "--leak-at", "60", "--log", log,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert "tank run: completed after" in done.stdout
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    # On a busy machine some deadlines are missed at 20x; they are skipped, never run late.
    assert summary["steps"] + summary["missed_deadlines"] == 1000
    assert summary["exit_code"] == 0 and summary["speed"] == 20.0
    assert set(summary["lateness_s"]) == {"p50", "p99", "max"}
    data = read_log(log)
    assert len(data) == summary["steps"] + 1
    t, level, status = data["t_planned_s"][:-1], data["level_cm"][:-1], data["status"]
    assert status[-1] == "safe_stop" and data["valve_ma"][-1] == 4.0
    assert np.all(status[:-1] == "ok")
    before = (t >= 40) & (t < 60)
    assert abs(level[before].mean() - 30.0) < 0.3
    after = (t >= 85) & (t < 100)
    assert abs(level[after].mean() - 30.0) < 0.3
    inflow = data["u_cmd_cm3s"][:-1]
    assert inflow[after].mean() > inflow[before].mean() + 20.0  # the law makes up the leak


def test_a_fault_option_drives_the_sim(gains_file, tmp_path):
    log = tmp_path / "run.csv"
    done = run_cli(
        "tank", "run", "--gains", gains_file(), "--duration", "40", "--speed", "40",
        "--fault", "sensor:0.5@20:25", "--log", log,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    data = read_log(log)
    t = data["t_planned_s"]
    faulted = data["status"] == "sensor_fault"
    # Sampled on the loop's clock, which lags the rig's by at most one step.
    assert faulted.any() and np.all((t[faulted] >= 19.9) & (t[faulted] < 25.1))
    assert np.all(data["valve_ma"][faulted] == 4.0)
    assert "sensor fault" in done.stderr


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_with_the_valve_closed_and_the_log_intact(
    signum, gains_file, tmp_path
):
    log = tmp_path / "run.csv"
    process = start_cli(
        "tank", "run", "--gains", gains_file(), "--duration", "inf", "--speed", "20",
        "--log", log,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            if log.exists() and len(log.read_text().splitlines()) > 30:
                break
            assert process.poll() is None, process.stderr.read()
            time.sleep(0.05)
        process.send_signal(signum)
        stdout, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr
    assert "tank run: " in stdout and "lateness p50" in stdout
    expected = "interrupted" if signum == signal.SIGINT else "terminated"
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == expected and summary["exit_code"] == 0
    lines = log.read_text().splitlines()
    assert all(line.count(",") == lines[0].count(",") for line in lines)
    data = read_log(log)
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0
    assert len(data) == summary["steps"] + 1


def test_a_default_run_from_a_closed_valve_follows_simulate_sampled(gains_file, tmp_path):
    # A user's first run: the rig's valve is closed (4 mA) and the tank at the scenario's
    # 10 cm. The default start (auto) begins at I = 0 as `smcjax simulate` does, instead of a
    # bumpless integral that would hold the valve shut. With the rig made ideal (the core's
    # model has no valve lag, noise or DAQ) the level follows the core's sampled trace,
    # read at the instants the loop sampled it: within 0.5 cm (2.5 % of the 20 cm step)
    # during the fill, on a loaded machine too, and within 0.05 cm once settled.
    from test_parity import scenario_toml

    document = gains_document(t1=40.0)
    gains = gains_file(document=document)
    (tmp_path / "scenario.toml").write_text(scenario_toml(document["scenario"]))
    core = start_cli(
        "simulate", tmp_path / "scenario.toml", "--mode", "sampled", "--out",
        tmp_path / "trace.csv",
    )  # fmt: skip
    log = tmp_path / "run.csv"
    done = run_cli(
        "tank", "run", "--gains", gains, "--speed", "10", "--valve-tau", "0", "--noise", "0",
        "--daq-bits", "0", "--log", log,
    )  # fmt: skip
    core.communicate(timeout=120)
    assert done.returncode == 0 and core.returncode == 0, done.stderr
    run = read_log(log)[:-1]
    trace = np.genfromtxt(tmp_path / "trace.csv", delimiter=",", names=True)
    assert run["status"][0] == "ok" and run["valve_ma"][0] > 19.9  # the valve opens at once
    expected = np.interp(run["t_actual_s"], trace["t"], trace["h"])
    deviation = np.abs(run["level_cm"] - expected)
    assert deviation.max() < 0.5
    assert deviation[run["t_planned_s"] >= 20.0].max() < 0.05
    assert abs(run["level_cm"][-1] - 30.0) < 0.05


def _error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("smcjax: error:")]


@pytest.mark.parametrize(
    "case",
    ["speed", "dt"],
)
def test_a_loop_that_cannot_keep_its_period_says_so_and_stops(case, gains_file, tmp_path):
    # --speed 1e7, or a rig dt of 1e-6 s: the simulated rig can never integrate as fast as
    # the clock runs, and each step has more process time to integrate than the last. The
    # run must end by itself (exit 4, one line) with the valve commanded closed. (A dt so
    # small that the scenario exceeds the step limit is refused at load, exit 2: the schema
    # tests cover that; t1 = 5 s keeps this one inside it.)
    if case == "speed":
        gains, extra = gains_file(), ["--speed", "1e7"]
    else:
        document = gains_document()
        document["scenario"]["simulation"].update(dt=1e-6, t1=5.0)
        gains, extra = gains_file(document=document), []
    log = tmp_path / "run.csv"
    start = time.monotonic()
    done = run_cli("tank", "run", "--gains", gains, "--duration", "inf", "--log", log, *extra)
    elapsed = time.monotonic() - start
    assert done.returncode == 4, done.stderr
    assert elapsed < 30.0
    assert "Traceback" not in done.stderr
    errors = _error_lines(done.stderr)
    assert len(errors) == 1 and "cannot keep up" in errors[0]
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_code"] == 4 and summary["exit_reason"] == "too_slow"
    assert summary["safe_stop_sent"]
    data = read_log(log)
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_one_signal_ends_a_long_wait_for_the_next_deadline(signum, gains_file, tmp_path):
    # A 60 s period in real time: the loop sleeps towards its next deadline, and one signal
    # must end the run at once (not after the sleep), with the valve closed.
    log = tmp_path / "run.csv"
    process = start_cli(
        "tank", "run", "--gains", gains_file(), "--duration", "inf", "--period", "60",
        "--log", log,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and log_rows(log) < 1:
            assert process.poll() is None, process.stderr.read()
            time.sleep(0.05)
        sent = time.monotonic()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=30)
        waited = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, stderr
    assert waited < 10.0
    data = read_log(log)
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0


def test_a_run_that_never_reaches_the_process_is_not_a_success(gains_file, tmp_path):
    log = tmp_path / "run.csv"
    url = f"modbus://127.0.0.1:{free_port()}"  # nobody listens there
    done = run_cli(
        "tank", "run", "--gains", gains_file(), "--io", url, "--duration", "2", "--timeout",
        "0.1", "--log", log,
    )  # fmt: skip
    assert done.returncode == 3, done.stderr
    assert "Traceback" not in done.stderr
    errors = _error_lines(done.stderr)
    assert len(errors) == 1 and "never reached the process" in errors[0]
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == "process_not_reached" and summary["exit_code"] == 3


def test_a_run_that_ends_without_the_process_is_not_a_success(gains_file, tmp_path):
    # The rig stops answering 1 s before the end; --lost-after (5 s) is never reached.
    log = tmp_path / "run.csv"
    done = run_cli(
        "tank", "run", "--gains", gains_file(), "--duration", "4", "--speed", "20",
        "--fault", "io@3", "--log", log,
    )  # fmt: skip
    assert done.returncode == 3, done.stderr
    errors = _error_lines(done.stderr)
    assert len(errors) == 1 and "ended without the process" in errors[0]
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == "process_lost" and summary["exit_code"] == 3


def test_rig_param_gives_the_simulated_tank_other_parameters_than_the_law(gains_file, tmp_path):
    # The rig's outflow coefficient is 45 while the law's model keeps the file's 55: the
    # integral makes up the difference, and the held inflow is the rig's 45 sqrt(30).
    log = tmp_path / "run.csv"
    done = run_cli(
        "tank", "run", "--gains", gains_file(), "--duration", "60", "--speed", "20",
        "--rig-param", "discharge=45", "--log", log,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    data = read_log(log)[:-1]
    settled = data["t_planned_s"] >= 40.0
    assert abs(data["level_cm"][settled].mean() - 30.0) < 0.3
    assert data["u_cmd_cm3s"][settled].mean() == pytest.approx(45.0 * 30.0**0.5, rel=0.03)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    spec=st.one_of(
        st.tuples(
            st.sampled_from(["R", "discharge", "F_in_max"]),
            st.one_of(
                st.floats(allow_nan=True).filter(lambda v: not 1e-6 <= v <= 1e6).map(repr),
                st.text(max_size=12),
            ),
        ).map("=".join),
        st.text(max_size=30).filter(
            lambda t: t.partition("=")[0] not in ("R", "discharge", "F_in_max")
        ),
    )
)
def test_bad_rig_params_are_refused_in_one_line(spec, gains_file, tmp_path):
    from smcjax._cli.main import main

    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = main(
            ["tank", "run", "--gains", str(gains_file()), f"--rig-param={spec}", "--log",
             str(tmp_path / "run.csv")]
        )  # fmt: skip
    lines = stderr.getvalue().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("smcjax: error: --rig-param")
    assert len(lines[0]) < 300


def test_a_served_rig_that_cannot_keep_up_says_so_and_stops(gains_file):
    # The served rig at --speed 1e7 (its own clock): a background update can never catch up.
    done = run_cli(
        "tank", "serve", "--gains", gains_file(), "--host", "127.0.0.1", "--port", "0",
        "--speed", "1e7", timeout=30.0,
    )  # fmt: skip
    assert done.returncode == 4, done.stderr
    assert "Traceback" not in done.stderr
    errors = _error_lines(done.stderr)
    assert len(errors) == 1 and "cannot keep up" in errors[0]


def test_the_earlier_no_bumpless_flag_means_start_cold():
    from smcjax._cli.main import build_parser

    base = ["tank", "run", "--gains", "G.json", "--log", "run.csv"]
    assert build_parser().parse_args(base).start == "auto"
    assert build_parser().parse_args([*base, "--no-bumpless"]).start == "cold"
