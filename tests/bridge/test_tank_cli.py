"""``smcjax tank run`` and ``tank serve`` from the command line.

Most runs are in-process on a virtual clock (``instant_clock``): a 100 s run takes a fraction
of a wall second and every step runs at its deadline, so the checks are exact. The runs that
are about wall time (a loop that cannot keep its period, a signal during a long sleep) use
the real clock; one test runs ``tank run`` as a user does, in its own process.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tank_helpers import (
    assert_one_error_line,
    cli,
    free_port,
    gains_document,
    log_rows,
    start_cli,
)

from smcjax._cli._output import MAX_SEED
from smcjax.bridge import load_gains, simulate_sampled

FUNCTION_SCOPED = [HealthCheck.function_scoped_fixture]


def read_log(path) -> np.ndarray:
    return np.atleast_1d(
        np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    )


def trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * np.diff(t) * (y[1:] + y[:-1])))


@pytest.mark.parametrize("command", [["tank"], ["tank", "run"], ["tank", "serve"]])
def test_help(command):
    done = cli(*command, "--help")
    assert done.code == 0 and "usage:" in done.out


def test_a_run_settles_recovers_from_the_leak_and_sums_up(gains_file, tmp_path, instant_clock):
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(), "--setpoint", "30", "--duration", "100",
        "--leak-at", "60", "--log", log,
    )  # fmt: skip
    assert done.code == 0, done.err
    assert "tank run: completed after 1000 steps" in done.out
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["steps"] == 1000 and summary["missed_deadlines"] == 0
    assert summary["exit_code"] == 0 and summary["safe_stop_sent"]
    data = read_log(log)
    assert len(data) == summary["steps"] + 1
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0
    run = data[:-1]
    t, level = run["t_planned_s"], run["level_cm"]
    assert np.all(run["status"] == "ok")
    before = (t >= 40) & (t < 60)
    assert abs(level[before].mean() - 30.0) < 0.3
    after = (t >= 85) & (t < 100)
    assert abs(level[after].mean() - 30.0) < 0.3
    inflow = run["u_cmd_cm3s"]
    assert inflow[after].mean() > inflow[before].mean() + 20.0  # the law makes up the leak
    # ISE and TV(u), from the log by their definitions (docs/tank-bridge.md): the trapezoid
    # of e^2 over the sample instants, and the sum of |u_k - u_(k-1)| over the commands.
    error = run["setpoint_cm"] - level
    assert summary["ise_cm2s"] == pytest.approx(trapezoid(error**2, t), rel=1e-9)
    assert summary["ise_time_s"] == pytest.approx(99.9)
    assert summary["tv_u_cm3s"] == pytest.approx(np.abs(np.diff(inflow)).sum(), rel=1e-9)
    assert summary["ise_cm2s"] > 0.0 and summary["tv_u_cm3s"] > 0.0
    assert f"ISE {summary['ise_cm2s']:.6g} cm^2 s over 99.9 s" in done.out
    assert f"TV(u) {summary['tv_u_cm3s']:.6g} cm^3/s" in done.out


def test_json_prints_the_summary_file_as_one_object(gains_file, tmp_path, instant_clock):
    log = tmp_path / "run.csv"
    done = cli("tank", "run", "--gains", gains_file(), "--duration", "5", "--json", "--log", log)
    assert done.code == 0, done.err
    lines = done.out.splitlines()
    assert len(lines) == 1
    printed = json.loads(lines[0])
    assert printed == json.loads((tmp_path / "run.summary.json").read_text())
    assert printed["schema"] == "smcjax.tank-run/1" and printed["steps"] == 50
    assert {"ise_cm2s", "ise_time_s", "tv_u_cm3s"} <= set(printed)
    assert "smcjax tank run:" in done.err  # the start line, off stdout


def test_a_fault_option_drives_the_sim_and_leaves_a_gap_in_the_ise(
    gains_file, tmp_path, instant_clock
):
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(), "--duration", "40",
        "--fault", "sensor:0.5@20:25", "--log", log,
    )  # fmt: skip
    assert done.code == 0, done.err
    run = read_log(log)[:-1]
    t = run["t_planned_s"]
    faulted = run["status"] == "sensor_fault"
    np.testing.assert_array_equal(faulted, (t >= 20.0 - 1e-9) & (t < 25.0 - 1e-9))
    assert np.all(run["valve_ma"][faulted] == 4.0) and np.all(np.isnan(run["level_cm"][faulted]))
    assert "sensor fault" in done.err
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    # No level from 20.0 s to 24.9 s: the intervals from 19.9 s to 25.0 s are left out.
    assert summary["ise_time_s"] == pytest.approx(39.9 - 5.1)
    measured = ~faulted
    error2 = (run["setpoint_cm"] - run["level_cm"]) ** 2
    pieces = [(t < 20.0 - 1e-9), (t >= 25.0 - 1e-9)]
    expected = sum(trapezoid(error2[piece], t[piece]) for piece in pieces)
    assert measured.sum() == pieces[0].sum() + pieces[1].sum()
    assert summary["ise_cm2s"] == pytest.approx(expected, rel=1e-9)
    # The closed valve was commanded through the fault: every step counts in TV(u).
    inflow = run["u_cmd_cm3s"]
    assert summary["tv_u_cm3s"] == pytest.approx(np.abs(np.diff(inflow)).sum(), rel=1e-9)


def test_an_ideal_rig_on_the_virtual_clock_is_the_sampled_simulation(
    gains_file, tmp_path, instant_clock
):
    # A user's first run: the rig's valve is closed (4 mA), the tank at the scenario's 10 cm.
    # The default start (auto) begins at I = 0 as `smcjax simulate` does; with the rig made
    # ideal (no valve lag, noise or DAQ) and every step at its deadline, the loop is the
    # sampled closed loop of simulate_sampled (which tests/bridge/test_parity.py holds to
    # the JAX core) up to the rounding of the 4-20 mA round trips.
    document = gains_document(t1=40.0)
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(document=document), "--valve-tau", "0",
        "--noise", "0", "--daq-bits", "0", "--log", log,
    )  # fmt: skip
    assert done.code == 0, done.err
    run = read_log(log)[:-1]
    trace = simulate_sampled(load_gains(tmp_path / "GAINS.json"))
    rows = trace.sample_rows[: len(run)]
    assert run["status"][0] == "ok" and run["valve_ma"][0] == 20.0  # the valve opens at once
    np.testing.assert_allclose(run["t_planned_s"], trace.t[rows], atol=1e-9)
    np.testing.assert_allclose(run["level_cm"], trace.h[rows], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(run["u_cmd_cm3s"], trace.u[rows], rtol=1e-6, atol=1e-6)
    assert abs(run["level_cm"][-1] - 30.0) < 0.05


@pytest.mark.parametrize("case", ["speed", "dt"])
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
    done = cli("tank", "run", "--gains", gains, "--duration", "inf", "--log", log, *extra)
    assert done.code == 4, done.err
    assert time.monotonic() - start < 30.0
    assert len(done.errors) == 1 and "cannot keep up" in done.errors[0]
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_code"] == 4 and summary["exit_reason"] == "too_slow"
    assert summary["safe_stop_sent"]
    data = read_log(log)
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0


def _signal_when(condition, signum: int, timeout: float = 60.0):
    """Send ``signum`` to this process once ``condition()`` holds, from a helper thread;
    the thread and a list that gets the monotonic time of the sending."""
    sent: list[float] = []

    def watch() -> None:
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.02)
        sent.append(time.monotonic())
        os.kill(os.getpid(), signum)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread, sent


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_one_signal_ends_a_long_wait_for_the_next_deadline(signum, gains_file, tmp_path):
    # A 60 s period in real time: the loop sleeps towards its next deadline, and one signal
    # must end the run at once (not after the sleep), with the valve closed.
    log = tmp_path / "run.csv"
    watcher, sent = _signal_when(lambda: log_rows(log) >= 1, signum)
    done = cli(
        "tank", "run", "--gains", gains_file(), "--duration", "inf", "--period", "60",
        "--log", log,
    )  # fmt: skip
    ended = time.monotonic()
    watcher.join()
    assert done.code == 0, done.err
    assert ended - sent[-1] < 10.0
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == ("interrupted" if signum == signal.SIGINT else "terminated")
    data = read_log(log)
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0


def test_a_signal_stops_a_real_process_with_the_valve_closed_and_the_log_intact(
    gains_file, tmp_path
):
    # The one `tank run` in its own process, as a user runs it: real time at 20x, stopped by
    # SIGTERM, with the summary printed as JSON.
    log = tmp_path / "run.csv"
    process = start_cli(
        "tank", "run", "--gains", gains_file(), "--duration", "inf", "--speed", "20",
        "--json", "--log", log,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and log_rows(log) <= 30:
            assert process.poll() is None, process.stderr.read()
            time.sleep(0.05)
        process.send_signal(signal.SIGTERM)
        stdout, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr and "smcjax tank run:" in stderr
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert json.loads(stdout) == summary
    assert summary["exit_reason"] == "terminated" and summary["exit_code"] == 0
    lines = log.read_text().splitlines()
    assert all(line.count(",") == lines[0].count(",") for line in lines)
    data = read_log(log)
    assert data["status"][-1] == "safe_stop" and data["valve_ma"][-1] == 4.0
    assert len(data) == summary["steps"] + 1


def test_a_run_that_never_reaches_the_process_is_not_a_success(
    gains_file, tmp_path, instant_clock
):
    log = tmp_path / "run.csv"
    url = f"modbus://127.0.0.1:{free_port()}"  # nobody listens there
    done = cli(
        "tank", "run", "--gains", gains_file(), "--io", url, "--duration", "2", "--timeout",
        "0.1", "--log", log,
    )  # fmt: skip
    assert done.code == 3, done.err
    assert len(done.errors) == 1 and "never reached the process" in done.errors[0]
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == "process_not_reached" and summary["exit_code"] == 3
    assert summary["ise_time_s"] == 0.0 and summary["tv_u_cm3s"] == 0.0  # nothing measured


def test_a_run_that_ends_without_the_process_is_not_a_success(gains_file, tmp_path, instant_clock):
    # The rig stops answering 1 s before the end; --lost-after (5 s) is never reached.
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(), "--duration", "4", "--fault", "io@3",
        "--log", log,
    )  # fmt: skip
    assert done.code == 3, done.err
    assert len(done.errors) == 1 and "ended without the process" in done.errors[0]
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == "process_lost" and summary["exit_code"] == 3
    run = read_log(log)[:-1]
    sent = run["status"] != "io_lost"  # the lost steps sent nothing: not in TV(u)
    assert not sent.all()
    expected = np.abs(np.diff(run["u_cmd_cm3s"][sent])).sum()
    assert summary["tv_u_cm3s"] == pytest.approx(expected, rel=1e-9)


def test_rig_param_gives_the_simulated_tank_other_parameters_than_the_law(
    gains_file, tmp_path, instant_clock
):
    # The rig's outflow coefficient is 45 while the law's model keeps the file's 55: the
    # integral makes up the difference, and the held inflow is the rig's 45 sqrt(30).
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(), "--duration", "60",
        "--rig-param", "discharge=45", "--log", log,
    )  # fmt: skip
    assert done.code == 0, done.err
    data = read_log(log)[:-1]
    settled = data["t_planned_s"] >= 40.0
    assert abs(data["level_cm"][settled].mean() - 30.0) < 0.3
    assert data["u_cmd_cm3s"][settled].mean() == pytest.approx(45.0 * 30.0**0.5, rel=0.03)


# ------------------------------------------------------------------------- bad arguments
@pytest.fixture(scope="module")
def gains_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "GAINS.json"
    path.write_text(json.dumps(gains_document()))
    return path


def _run(gains_path, tmp_path, *extra):
    log = tmp_path / "run.csv"
    done = cli("tank", "run", "--gains", gains_path, "--log", log, *extra)
    return done, log


@settings(max_examples=25, deadline=None, suppress_health_check=FUNCTION_SCOPED)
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
def test_bad_rig_params_are_refused_in_one_line(spec, gains_path, tmp_path):
    done, log = _run(gains_path, tmp_path, f"--rig-param={spec}")
    assert_one_error_line(done, "smcjax: error: --rig-param")
    assert not log.exists()


#: Loop currents outside 4..20 mA (and what is not a current at all).
NOT_A_VALVE_CURRENT = st.one_of(
    st.floats(max_value=4.0, exclude_max=True),
    st.floats(min_value=20.0, exclude_min=True),
    st.just(math.nan),
)


@settings(max_examples=30, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(current=NOT_A_VALVE_CURRENT, command=st.sampled_from(["run", "serve"]))
def test_a_valve_command_outside_4_to_20_ma_is_refused(current, command, gains_path, tmp_path):
    # `tank serve` is refused before it listens: the port is never taken.
    if command == "run":
        done, log = _run(gains_path, tmp_path, f"--valve0={current!r}")
        assert not log.exists()
    else:
        done = cli("tank", "serve", "--port", "0", f"--valve0={current!r}")
    assert_one_error_line(done, "--valve0", "4 to 20 mA")


@settings(max_examples=20, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(
    current=st.one_of(
        st.floats(max_value=0.0, exclude_max=True),
        st.floats(min_value=24.0, exclude_min=True),
        st.just(math.nan),
    )
)
def test_a_forced_sensor_current_outside_the_daq_range_is_refused(current, gains_path, tmp_path):
    done, log = _run(gains_path, tmp_path, f"--fault=sensor:{current!r}@1:2")
    assert_one_error_line(done, "--fault", "0 to 24 mA")
    assert not log.exists()


@pytest.mark.parametrize("current", ["4", "12.5", "20"])
def test_valve_commands_inside_the_loop_are_accepted(current, gains_path, tmp_path, instant_clock):
    done, _ = _run(gains_path, tmp_path, "--valve0", current, "--duration", "1")
    assert done.code == 0, done.err


#: Every time, level or current option of `tank run` and values it must refuse: NaN for all,
#: and whatever is outside the range its help gives.
OPTION_VALUES = {
    "--duration": st.one_of(st.floats(max_value=0.0), st.just(-math.inf)),
    "--period": st.one_of(st.floats(max_value=0.0), st.just(math.inf)),
    "--speed": st.one_of(st.floats(max_value=0.0), st.just(math.inf)),
    "--lost-after": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.just(math.inf)),
    "--timeout": st.one_of(st.floats(max_value=0.0), st.just(math.inf)),
    "--stale-after": st.one_of(st.floats(max_value=0.0), st.just(math.inf)),
    "--level0": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.floats(70.0001)),
    "--leak-at": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.just(math.inf)),
    "--leak": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.just(math.inf)),
    "--noise": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.just(math.inf)),
    "--valve-tau": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.just(math.inf)),
    "--model-floor": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.floats(70.0)),
    "--rangeability": st.one_of(st.floats(max_value=1.0), st.just(math.inf)),
    "--setpoint": st.one_of(st.floats(max_value=0.0, exclude_max=True), st.floats(57.4)),
    "--high": st.one_of(st.floats(max_value=0.0), st.floats(95.0)),
    "--high-high": st.one_of(st.floats(max_value=90.0), st.floats(100.0, exclude_min=True)),
}


@settings(max_examples=80, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(
    option_value=st.sampled_from(sorted(OPTION_VALUES)).flatmap(
        lambda option: st.tuples(
            st.just(option), st.one_of(OPTION_VALUES[option], st.just(math.nan))
        )
    )
)
def test_every_time_level_and_current_option_refuses_bad_values_in_one_line(
    option_value, gains_path, tmp_path
):
    option, value = option_value
    done, log = _run(gains_path, tmp_path, f"{option}={value!r}")
    assert_one_error_line(done, "smcjax: error:", option)
    assert not log.exists()


def _not_a_seed(text: str) -> bool:
    try:
        return not 0 <= int(text) <= MAX_SEED
    except ValueError:
        return True


@settings(max_examples=30, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(
    seed=st.one_of(
        st.integers(max_value=-1),
        st.integers(min_value=MAX_SEED + 1),
        st.floats(allow_nan=True).map(repr),
        st.text(max_size=10).filter(_not_a_seed),
    )
)
def test_seeds_are_bounded_as_tune_bounds_them(seed, gains_path, tmp_path):
    ran, log = _run(gains_path, tmp_path, f"--seed={seed}")
    tuned = cli("tune", "scenario.toml", "--out", tmp_path / "G.json", f"--seed={seed}")
    assert ran.code == tuned.code == 2
    assert len(ran.errors) == 1 and len(tuned.errors) == 1
    # argparse's line, "smcjax tank run: error: argument --seed: ...", the same after the prog.
    assert ran.errors[0].partition(": error: ")[2] == tuned.errors[0].partition(": error: ")[2]
    assert not log.exists()


@pytest.mark.parametrize("seed", ["0", str(MAX_SEED)])
def test_the_seed_bounds_are_accepted(seed, gains_path, tmp_path, instant_clock):
    done, _ = _run(gains_path, tmp_path, "--seed", seed, "--duration", "1")
    assert done.code == 0, done.err


@pytest.mark.parametrize(
    "option",
    [
        ["--level0", "20"],
        ["--valve0", "4"],
        ["--leak-at", "0"],
        ["--leak", "0"],
        ["--noise", "0"],
        ["--valve-tau", "0"],
        ["--daq-bits", "12"],
        ["--fault", "io@1"],
        ["--seed", "0"],
        ["--rig-param", "R=17.5"],
    ],
)
@pytest.mark.parametrize("url", ["modbus://127.0.0.1:5020", "opc.tcp://127.0.0.1:4840"])
def test_a_rig_option_given_for_a_served_process_is_refused(option, url, gains_path, tmp_path):
    # Even with its default value (--valve0 4, --seed 0) or a falsy one (--leak-at 0): the
    # option would be silently ignored, the served rig having its own.
    done, log = _run(gains_path, tmp_path, "--io", url, *option)
    assert_one_error_line(done, f"{option[0]} applies to --io sim only", "tank serve")
    assert not log.exists()


def test_a_served_rig_that_cannot_keep_up_says_so_and_stops(gains_file):
    # The served rig at --speed 1e7 (its own clock): a background update can never catch up.
    done = cli(
        "tank", "serve", "--gains", gains_file(), "--host", "127.0.0.1", "--port", "0",
        "--speed", "1e7",
    )  # fmt: skip
    assert done.code == 4, done.err
    assert len(done.errors) == 1 and "cannot keep up" in done.errors[0]


def test_the_earlier_no_bumpless_flag_means_start_cold():
    from smcjax._cli.main import build_parser

    base = ["tank", "run", "--gains", "G.json", "--log", "run.csv"]
    assert build_parser().parse_args(base).start == "auto"
    assert build_parser().parse_args([*base, "--no-bumpless"]).start == "cold"
