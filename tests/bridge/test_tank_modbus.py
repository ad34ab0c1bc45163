"""The loop against a Modbus TCP peer: the register map, ``smcjax tank serve`` in another
process, a server stopped mid-run, a server restarted mid-run, and a peer that never answers.

Every server listens on a free loopback port (bound to port 0 on 127.0.0.1). ``tank run``
runs in this process; ``tank serve`` runs in its own once, as a user runs it.
"""

from __future__ import annotations

import io
import json
import re
import socket
import threading
import time

import numpy as np
import pytest
from tank_helpers import (
    RIG_PARAMS,
    STABLE_GAINS,
    assert_one_error_line,
    cli,
    log_rows,
    start_cli,
    wait_for_line,
)

from smcjax.bridge import (
    EqualPercentageValve,
    LoopConfig,
    ModbusProcessIO,
    PiSmcGains,
    PiSmcLaw,
    PiSmcSettings,
    ProcessConfig,
    ProcessIOError,
    RealTimeLoop,
    Reference,
    ScaledClock,
    SimProcess,
    StepLog,
    TankModbusServer,
    TankParams,
    position_to_current,
)
from smcjax.bridge.io.modbus import (
    HR_FAULT_LEAK,
    HR_FAULT_SENSOR_UA,
    HR_VALVE_UA,
    IR_LEVEL_TRUE_CCM,
    IR_LEVEL_UA,
    IR_STATUS,
    IR_TIME_MS_HI,
    IR_TIME_MS_LO,
)
from smcjax.bridge.io.served import STATUS_LEAK_OPEN, STATUS_SENSOR_FAULT

RIG = TankParams(**RIG_PARAMS)


def start_server(port: int = 0, speed: float = 1.0) -> TankModbusServer:
    server = TankModbusServer(
        SimProcess(ProcessConfig(plant=RIG, level0=10.0)), host="127.0.0.1", port=port, speed=speed
    )
    server.start_thread()
    return server


def read_log(text: str) -> np.ndarray:
    return np.genfromtxt(
        io.StringIO(text), delimiter=",", names=True, dtype=None, encoding="utf-8"
    )


def test_the_register_map():
    server = start_server(speed=10.0)
    client = ModbusProcessIO("127.0.0.1", server.port, timeout=1.0)
    try:
        client.connect()
        first = client.read_inputs()
        level_ua = 4000 + 16000 * first[IR_LEVEL_TRUE_CCM] / 100.0 / RIG.H
        assert abs(first[IR_LEVEL_UA] - level_ua) < 60  # noise + 12-bit DAQ
        assert client.read_valve_ma() == 4.0  # closed at power-up
        client.write_valve_ma(12.5)
        assert client.read_valve_ma() == 12.5
        time.sleep(0.05)
        second = client.read_inputs()
        elapsed_ms = [(r[IR_TIME_MS_HI] << 16) | r[IR_TIME_MS_LO] for r in (first, second)]
        assert elapsed_ms[1] > elapsed_ms[0]
        client.write_holding(HR_FAULT_SENSOR_UA, 2000)
        assert client.read_sensor_ma() == pytest.approx(2.0, abs=0.01)  # 12-bit DAQ
        assert client.last_input_registers[IR_STATUS] & STATUS_SENSOR_FAULT
        client.write_holding(HR_FAULT_SENSOR_UA, 0)
        assert client.read_sensor_ma() > 3.8
        assert server.process.valve_command_ma == pytest.approx(12.5, abs=0.01)
        client.write_holding(HR_VALVE_UA, 4000)
        # FAULT_LEAK opens the leak now, with the leak rule of --leak-at (0.2 discharge).
        assert not client.read_inputs()[IR_STATUS] & STATUS_LEAK_OPEN
        client.write_holding(HR_FAULT_LEAK, 1)
        assert client.read_inputs()[IR_STATUS] & STATUS_LEAK_OPEN
        plant = server.process.config.plant
        assert plant.leak == pytest.approx(0.2 * RIG.discharge)
        assert 0.0 < plant.leak_start <= server.process.time
    finally:
        client.close()
        server.stop()


def make_modbus_loop(port: int, speed: float, duration: float, **kwargs):
    clock = ScaledClock(speed)
    law = PiSmcLaw(
        PiSmcGains(**STABLE_GAINS),
        PiSmcSettings(boundary=0.5),
        RIG,
        sample_time=0.1,
        model_level_floor=1.0,
    )
    stream = io.StringIO()
    messages: list[str] = []
    loop = RealTimeLoop(
        ModbusProcessIO("127.0.0.1", port, timeout=0.2),
        law,
        Reference.constant(30.0),
        RIG,
        LoopConfig.for_plant(RIG, period=0.1, duration=duration, **kwargs),
        log=StepLog(stream),
        clock=clock,
        notify=messages.append,
    )
    return loop, stream, messages


def test_a_server_restarted_mid_run_is_reconnected_with_the_valve_closed():
    server = start_server(speed=20.0)
    port = server.port
    loop, stream, messages = make_modbus_loop(port, speed=20.0, duration=50.0, lost_after=30.0)
    replacement: list[TankModbusServer] = []

    def restart() -> None:
        time.sleep(0.8)
        server.stop()
        time.sleep(0.4)
        replacement.append(start_server(port=port, speed=20.0))

    helper = threading.Thread(target=restart)
    helper.start()
    try:
        summary = loop.run()
    finally:
        helper.join()
        for running in replacement:
            running.stop()
    log = read_log(stream.getvalue())
    status = log["status"].tolist()
    assert summary.exit_code == 0, summary.message
    assert "io_lost" in status and "reconnected" in status
    back = status.index("reconnected")
    assert log["valve_ma"][back] == 4.0
    assert status[back + 1] == "ok" and status[-2] == "ok"
    assert any("reconnected" in m for m in messages)
    # The fresh rig starts at 10 cm again with its valve closed, and is brought to 30 cm.
    assert replacement and replacement[0].process.valve_command_ma == 4.0
    assert log["level_cm"][-2] > 20.0


def test_a_peer_that_never_answers_times_out():
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        client = ModbusProcessIO("127.0.0.1", listener.getsockname()[1], timeout=0.2)
        client.connect()
        started = time.monotonic()
        with pytest.raises(ProcessIOError, match="failed"):
            client.read_sensor_ma()
        assert time.monotonic() - started < 5.0
        client.close()


def _serve(gains_path, *extra, speed="20"):
    server = start_cli(
        "tank", "serve", "--port", "0", "--speed", speed, "--gains", gains_path, *extra
    )  # fmt: skip
    line = wait_for_line(server, "modbus://")
    port = int(re.search(r"modbus://127\.0\.0\.1:(\d+)", line).group(1))
    return server, port


def test_tank_run_against_tank_serve_in_another_process(gains_file, tmp_path):
    # The rig powers up at 30 cm with the valve passing the outflow there (18.67 mA), so the
    # loop's bumpless start must take over without a bump and hold the level.
    valve = EqualPercentageValve(RIG.F_in_max, 50.0)
    steady_ma = position_to_current(valve.position(RIG.discharge * np.sqrt(30.0)))
    gains = gains_file()
    server, port = _serve(gains, "--level0", "30", "--valve0", f"{steady_ma:.4f}", speed="10")
    try:
        log = tmp_path / "run.csv"
        done = cli(
            "tank", "run", "--gains", gains, "--io", f"modbus://127.0.0.1:{port}",
            "--speed", "10", "--duration", "15", "--log", log,
        )  # fmt: skip
        assert done.code == 0, done.err
        assert "completed" in done.out
        data = np.genfromtxt(log, delimiter=",", names=True, dtype=None, encoding="utf-8")
        assert set(data["status"][:-1]) == {"ok"}
        assert data["valve_ma"][0] == pytest.approx(steady_ma, abs=0.05)  # bumpless
        assert np.all(np.abs(data["level_cm"][:-1] - 30.0) < 1.0)
        assert abs(data["level_cm"][:-1].mean() - 30.0) < 0.3
        summary = json.loads((tmp_path / "run.summary.json").read_text())
        assert summary["io"] == f"modbus://127.0.0.1:{port}"
    finally:
        server.terminate()
        server.wait(timeout=30)
    assert server.returncode == 0


def test_a_server_stopped_mid_run_ends_the_run_with_exit_3(gains_file, tmp_path):
    server = start_server(speed=20.0)
    log = tmp_path / "run.csv"

    def stop_after_30_steps() -> None:
        deadline = time.monotonic() + 60.0
        while log_rows(log) < 30 and time.monotonic() < deadline:
            time.sleep(0.02)
        server.stop()

    helper = threading.Thread(target=stop_after_30_steps, daemon=True)
    helper.start()
    try:
        done = cli(
            "tank", "run", "--gains", gains_file(), "--io", f"modbus://127.0.0.1:{server.port}",
            "--speed", "20", "--duration", "inf", "--lost-after", "4", "--timeout", "0.2",
            "--log", log,
        )  # fmt: skip
    finally:
        helper.join()
        server.stop()
    assert done.code == 3, done.err
    assert "Traceback" not in done.err
    assert f"smcjax: error: lost the process at modbus://127.0.0.1:{server.port}" in done.err
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    assert summary["exit_reason"] == "process_lost" and summary["exit_code"] == 3
    data = np.genfromtxt(log, delimiter=",", names=True, dtype=None, encoding="utf-8")
    status = data["status"].tolist()
    assert status[-1] == "safe_stop" and "io_lost" in status
    first_lost = status.index("io_lost")
    assert set(status[:first_lost]) == {"ok"} and first_lost >= 30
    assert set(status[first_lost:-1]) == {"io_lost"}
    assert len(data) == summary["steps"] + 1


def test_serve_refuses_a_port_in_use():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        done = cli("tank", "serve", "--port", taken.getsockname()[1])
    assert assert_one_error_line(done).startswith("smcjax: error: cannot listen on 127.0.0.1:")
