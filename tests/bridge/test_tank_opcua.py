"""The loop against an OPC UA peer: the node map read and written by an independent asyncua
client, ``tank run --io opc.tcp://`` filling ``tank serve --protocol opcua`` (in another
process) to its set-point, and the faults: a server stopped mid-run, stale values and bad
quality codes each end the run with exit 3, the valve commanded closed and every step logged.

Every server listens on a free loopback port (bound to port 0 on 127.0.0.1). Times are scaled
down as in test_tank_modbus.py, at ``--speed 5``: a period of 0.1 s is 20 ms of wall time,
well above an OPC UA step's two round trips on a loaded machine.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import socket
import string
import sys
import threading
import time

import numpy as np
import pytest
from asyncua import Client, ua
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tank_helpers import (
    RIG_PARAMS,
    STABLE_GAINS,
    assert_one_error_line,
    cli,
    log_rows,
    start_cli,
    wait_for_line,
)

from smcjax import ConfigError
from smcjax.bridge import (
    NAMESPACE_URI,
    NODE_MAP,
    SERVE_PROTOCOLS,
    EqualPercentageValve,
    Fault,
    LoopConfig,
    OpcUaProcessIO,
    PiSmcGains,
    PiSmcLaw,
    PiSmcSettings,
    ProcessConfig,
    ProcessIOError,
    RealTimeLoop,
    Reference,
    ScaledClock,
    SimProcess,
    TankOpcUaServer,
    TankParams,
    open_io,
    open_server,
    position_to_current,
)
from smcjax.bridge.io.served import STATUS_SENSOR_FAULT

RIG = TankParams(**RIG_PARAMS)
SPEED = "5"
FUNCTION_SCOPED = [HealthCheck.function_scoped_fixture]


def read_log(path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")


def start_server(speed: float = 5.0, **rig) -> TankOpcUaServer:
    process = SimProcess(ProcessConfig(plant=RIG, **{"level0": 10.0, **rig}))
    server = TankOpcUaServer(process, host="127.0.0.1", port=0, speed=speed)
    server.start_thread(timeout=60.0)  # the standard address space takes seconds to load
    return server


def steady_valve_ma(level: float) -> float:
    """The valve command whose inflow is the outflow at ``level``: the rig holds it."""
    valve = EqualPercentageValve(RIG.F_in_max, 50.0)
    return position_to_current(valve.position(RIG.discharge * np.sqrt(level)))


@pytest.fixture(scope="module")
def rig():
    """One served rig for the tests that leave it serving; each resets what it set. It
    powers up holding 20 cm, so that the level is inside the span whatever came first."""
    server = start_server(level0=20.0, initial_valve_ma=steady_valve_ma(20.0))
    yield server
    server.stop()


def url_of(server: TankOpcUaServer) -> str:
    return f"opc.tcp://127.0.0.1:{server.port}"


def write_node(url: str, name: str, value: ua.Variant) -> None:
    """Write one variable with a plain asyncua client of its own (not smcjax's)."""

    async def write() -> None:
        async with Client(url, timeout=5) as client:
            index = await client.get_namespace_index(NAMESPACE_URI)
            await client.get_node(f"ns={index};s=Tank.{name}").write_value(ua.DataValue(value))

    asyncio.run(write())


# ------------------------------------------------------------- an independent client
def test_an_independent_client_reads_the_level_and_writes_the_valve(rig):
    async def session() -> dict:
        seen: dict = {}
        async with Client(url_of(rig), timeout=5) as client:
            index = await client.get_namespace_index(NAMESPACE_URI)

            def node(name):
                return client.get_node(f"ns={index};s=Tank.{name}")

            # The browse tree: Objects/Tank holds the node map, nothing else.
            tank = await client.nodes.objects.get_child([f"{index}:Tank"])
            names = [(await child.read_browse_name()).Name for child in await tank.get_children()]
            seen["names"] = names
            # Typed variables with engineering units and ranges.
            level, current, valve = node("Level"), node("LevelCurrent"), node("ValveCommand")
            seen["types"] = {
                name: (await node(name).read_data_type()).Identifier
                for name in ("Level", "Status", "Heartbeat", "FaultLeak")
            }
            seen["typedef"] = (await level.read_type_definition()).Identifier
            seen["units"] = {
                name: await (await node(name).get_child(["0:EngineeringUnits"])).read_value()
                for name in ("Level", "LevelCurrent", "ValveCommand", "Inflow")
            }
            seen["valve_range"] = await (await valve.get_child(["0:EURange"])).read_value()
            # One Read: the level, its current and the true level from one refresh.
            seen["read"] = await client.read_attributes(
                [level, current, node("TrueLevel"), node("Status")]
            )
            await valve.write_value(20.0)  # a plain float: a Double, the node's type
            seen["valve_back"] = await valve.read_value()
            seen["process_valve"] = rig.process.valve_command_ma
            refused = {}
            for name, value in (("ValveCommand", 25.0), ("ValveCommand", math.nan)):
                try:
                    await node(name).write_value(value)
                except ua.UaStatusCodeError as exc:
                    refused[f"{name}={value}"] = exc.code
            try:
                await level.write_value(3.0)
            except ua.UaStatusCodeError as exc:
                refused["Level"] = exc.code
            seen["refused"] = refused
            seen["valve_after_refusals"] = await valve.read_value()
            await asyncio.sleep(0.2)  # 1 s of process time: the stem follows its 1 s lag
            seen["opened"] = await client.read_values([node("ValvePosition"), node("Inflow")])
            # A broken wire through the simulation-only variable: the level turns Bad.
            await node("FaultSensorCurrent").write_value(2.0)
            seen["broken"] = await client.read_attributes([current, level, node("Status")])
            await node("FaultSensorCurrent").write_value(0.0)
            seen["mended"] = await level.read_data_value()
            await valve.write_value(4.0)
        return seen

    seen = asyncio.run(session())
    assert seen["names"] == [spec.name for spec in NODE_MAP]
    assert seen["types"] == {
        "Level": ua.ObjectIds.Double,
        "Status": ua.ObjectIds.UInt16,
        "Heartbeat": ua.ObjectIds.UInt32,
        "FaultLeak": ua.ObjectIds.Boolean,
    }
    assert seen["typedef"] == ua.ObjectIds.AnalogItemType
    # UNECE Recommendation 20 codes; UnitId is the code's ASCII bytes (OPC UA Part 8).
    codes = {"Level": b"CMT", "LevelCurrent": b"4K", "ValveCommand": b"4K", "Inflow": b"2J"}
    for name, code in codes.items():
        unit = seen["units"][name]
        assert unit.UnitId == int.from_bytes(code, "big"), name
        assert unit.NamespaceUri == "http://www.opcfoundation.org/UA/units/un/cefact"
    assert seen["units"]["Level"].DisplayName.Text == "cm"
    assert seen["units"]["LevelCurrent"].DisplayName.Text == "mA"
    assert (seen["valve_range"].Low, seen["valve_range"].High) == (4.0, 20.0)

    level, current, true_level, status = seen["read"]
    assert all(value.StatusCode.is_good() for value in seen["read"])
    # The level is the current's, over the transmitter's span 0..H; within noise and one
    # 12-bit step of the true level.
    assert 15.0 < level.Value.Value < 25.0
    assert level.Value.Value == pytest.approx((current.Value.Value - 4.0) / 16.0 * RIG.H)
    assert abs(level.Value.Value - true_level.Value.Value) < 0.2
    assert level.SourceTimestamp is not None
    assert status.Value.VariantType == ua.VariantType.UInt16

    assert seen["valve_back"] == 20.0 and seen["process_valve"] == pytest.approx(20.0)
    assert seen["refused"] == {
        "ValveCommand=25.0": ua.StatusCodes.BadOutOfRange,
        "ValveCommand=nan": ua.StatusCodes.BadOutOfRange,
        "Level": ua.StatusCodes.BadUserAccessDenied,
    }
    assert seen["valve_after_refusals"] == 20.0
    position, inflow = seen["opened"]
    assert position > 0.3 and inflow > 0.0

    broken_current, broken_level, broken_status = seen["broken"]
    assert broken_current.Value.Value == pytest.approx(2.0, abs=0.01)  # 12-bit DAQ
    assert broken_level.StatusCode.value == ua.StatusCodes.BadSensorFailure
    assert broken_status.Value.Value & STATUS_SENSOR_FAULT
    assert seen["mended"].StatusCode.is_good()
    assert rig.process.valve_command_ma == 4.0


# ----------------------------------------------------------- tank run, tank serve
@pytest.mark.slow  # tank serve in its own process: the import and the address space, seconds
def test_tank_run_fills_tank_serve_to_its_setpoint(gains_file, tmp_path):
    # The served rig holds 20 cm (its valve passing the outflow there); the loop takes over
    # without a bump and fills the tank to the gains file's 30 cm.
    steady_ma = steady_valve_ma(20.0)
    gains = gains_file()
    server = start_cli(
        "tank", "serve", "--protocol", "opcua", "--port", "0", "--speed", SPEED,
        "--gains", gains, "--level0", "20", "--valve0", f"{steady_ma:.4f}",
    )  # fmt: skip
    try:
        line = wait_for_line(server, "opc.tcp://")
        port = int(re.search(r"opc\.tcp://127\.0\.0\.1:(\d+)", line).group(1))
        log = tmp_path / "run.csv"
        done = cli(
            "tank", "run", "--gains", gains, "--io", f"opc.tcp://127.0.0.1:{port}",
            "--speed", SPEED, "--duration", "16", "--log", log,
        )  # fmt: skip
        assert done.code == 0, done.err
        assert "completed" in done.out
        data = read_log(log)
        assert set(data["status"][:-1]) == {"ok"} and data["status"][-1] == "safe_stop"
        levels = data["level_cm"][:-1]
        assert abs(levels[0] - 20.0) < 1.0  # the served rig's level
        settled = levels[data["t_planned_s"][:-1] >= 13.0]
        assert len(settled) > 10 and np.all(np.abs(settled - 30.0) < 0.5)
        summary = json.loads((tmp_path / "run.summary.json").read_text())
        assert summary["io"] == f"opc.tcp://127.0.0.1:{port}"
    finally:
        server.terminate()
        server.wait(timeout=30)
    assert server.returncode == 0


def _stop_after(log, rows: int, action) -> threading.Thread:
    def wait_then_act() -> None:
        deadline = time.monotonic() + 60.0
        while log_rows(log) < rows and time.monotonic() < deadline:
            time.sleep(0.01)
        action()

    helper = threading.Thread(target=wait_then_act, daemon=True)
    helper.start()
    return helper


def _assert_lost_after_ok_steps(log, summary: dict, rows: int) -> np.ndarray:
    """The log: ok steps, then io_lost ones with the valve closed, then the safe stop."""
    data = read_log(log)
    status = data["status"].tolist()
    assert status[-1] == "safe_stop" and "io_lost" in status
    first_lost = status.index("io_lost")
    assert set(status[:first_lost]) == {"ok"} and first_lost >= rows
    assert set(status[first_lost:-1]) == {"io_lost"}  # no reconnection to unusable values
    # Closed from the step after the loss on (the loss's own step logs the command it could
    # not send, if it was the write that failed).
    assert np.all(data["valve_ma"][first_lost + 1 :] == 4.0)
    assert len(data) == summary["steps"] + 1  # every step logged, and the safe stop
    assert summary["exit_reason"] == "process_lost" and summary["exit_code"] == 3
    return data


def test_a_server_stopped_mid_run_ends_the_run_with_exit_3(gains_file, tmp_path):
    server = start_server()
    log = tmp_path / "run.csv"
    helper = _stop_after(log, 20, server.stop)
    try:
        done = cli(
            "tank", "run", "--gains", gains_file(), "--io", url_of(server), "--speed", SPEED,
            "--duration", "inf", "--lost-after", "1", "--timeout", "0.2", "--log", log,
        )  # fmt: skip
    finally:
        helper.join()
        server.stop()
    assert done.code == 3, done.err
    assert "Traceback" not in done.err
    assert f"smcjax: error: lost the process at {url_of(server)}" in done.err
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    _assert_lost_after_ok_steps(log, summary, 20)
    # Nothing answers any more: the closing command is logged, and said not to have gone.
    assert summary["safe_stop_sent"] is False
    assert "could not command the valve closed" in done.err


#: Values a served rig can be made to give that the loop must not use: frozen (stale), and
#: quality codes other than Good (Bad and Uncertain alike): a simulation-only variable and
#: what it is set to.
UNUSABLE = {
    "stale": ("FaultFreeze", ua.Variant(True, ua.VariantType.Boolean), "stale values"),
    "bad": (
        "FaultQuality",
        ua.Variant(ua.StatusCodes.BadSensorFailure, ua.VariantType.UInt32),
        "quality BadSensorFailure (0x808C0000)",
    ),
    "uncertain": (
        "FaultQuality",
        ua.Variant(ua.StatusCodes.UncertainLastUsableValue, ua.VariantType.UInt32),
        "quality UncertainLastUsableValue",
    ),
}


def _inject(rig: TankOpcUaServer, case: str) -> None:
    if case == "io":  # the rig's scheduled io fault (`tank serve --fault io@T0`), from now on
        rig.process.faults.append(Fault("io", start=0.0))
    else:
        name, value, _ = UNUSABLE[case]
        write_node(url_of(rig), name, value)


@pytest.mark.parametrize("case", [*sorted(UNUSABLE), "io"])
def test_unusable_values_end_the_run_with_exit_3_and_the_valve_closed(
    case, rig, gains_file, tmp_path
):
    reason = "quality BadNoCommunication (0x80310000)" if case == "io" else UNUSABLE[case][2]
    log = tmp_path / "run.csv"
    helper = _stop_after(log, 20, lambda: _inject(rig, case))
    try:
        done = cli(
            "tank", "run", "--gains", gains_file(), "--io", url_of(rig), "--speed", SPEED,
            "--duration", "inf", "--lost-after", "1", "--stale-after", "0.3", "--log", log,
        )  # fmt: skip
    finally:
        helper.join()
        rig.frozen, rig.forced_quality = False, 0
        rig.process.faults = [fault for fault in rig.process.faults if fault.kind != "io"]
    assert done.code == 3, done.err
    assert "Traceback" not in done.err
    error = done.errors[-1]
    assert error.startswith(f"smcjax: error: lost the process at {url_of(rig)}")
    assert reason in error, error
    summary = json.loads((tmp_path / "run.summary.json").read_text())
    _assert_lost_after_ok_steps(log, summary, 20)
    if case == "io":
        # The device behind the server does not answer: nor does it take a command.
        assert summary["safe_stop_sent"] is False
    else:
        # The server still answers: the valve on the rig itself is closed.
        assert summary["safe_stop_sent"] is True
        assert rig.process.valve_command_ma == 4.0


@pytest.mark.slow  # two servers, one after the other on the same port
def test_a_server_restarted_mid_run_is_reconnected_with_the_valve_closed():
    first = start_server()
    port = first.port
    messages: list[str] = []
    loop = RealTimeLoop(
        OpcUaProcessIO("127.0.0.1", port, timeout=0.2),
        PiSmcLaw(
            PiSmcGains(**STABLE_GAINS),
            PiSmcSettings(boundary=0.5),
            RIG,
            sample_time=0.1,
            model_level_floor=1.0,
        ),
        Reference.constant(30.0),
        RIG,
        LoopConfig.for_plant(RIG, period=0.1, duration=None, lost_after=600.0),
        clock=ScaledClock(5.0),
        notify=messages.append,
    )
    loop.keep_rows = True
    replacement: list[TankOpcUaServer] = []

    def statuses() -> list[str]:
        return [row["status"] for row in list(loop.rows)]

    def restart_then_stop() -> None:
        deadline = time.monotonic() + 60.0
        while len(loop.rows) < 20 and time.monotonic() < deadline:
            time.sleep(0.01)
        first.stop()
        fresh = TankOpcUaServer(
            SimProcess(ProcessConfig(plant=RIG, level0=10.0)), port=port, speed=5.0
        )
        replacement.append(fresh)
        fresh.start_thread(timeout=60.0)
        while time.monotonic() < deadline:
            seen = statuses()
            if "reconnected" in seen and seen[seen.index("reconnected") :].count("ok") >= 10:
                break
            time.sleep(0.01)
        loop.request_stop()

    helper = threading.Thread(target=restart_then_stop, daemon=True)
    helper.start()
    try:
        summary = loop.run()
    finally:
        helper.join()
        for server in (first, *replacement):
            server.stop()
    status = [row["status"] for row in loop.rows]
    assert summary.exit_code == 0, summary.message
    assert "io_lost" in status and "reconnected" in status
    back = status.index("reconnected")
    assert set(status[:back]) == {"ok", "io_lost"}
    assert loop.rows[back]["valve_ma"] == 4.0  # the fresh rig's first command: closed
    assert status[back + 1] == "ok" and status[-1] == "safe_stop"
    assert any("reconnected" in message for message in messages)


# ------------------------------------------------------------------------ bad input
def test_tank_serve_refuses_a_port_in_use():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        done = cli("tank", "serve", "--protocol", "opcua", "--port", taken.getsockname()[1])
    assert assert_one_error_line(done).startswith("smcjax: error: cannot listen on 127.0.0.1:")


@settings(max_examples=25, deadline=None)
@given(
    protocol=st.one_of(
        st.text(max_size=40), st.text(string.ascii_letters, min_size=300, max_size=2000)
    ).filter(lambda p: p not in SERVE_PROTOCOLS)
)
def test_tank_serve_refuses_an_unknown_protocol_in_one_line(protocol):
    done = cli("tank", "serve", f"--protocol={protocol}", "--port", "0")
    line = assert_one_error_line(done, "smcjax: error: --protocol ")
    assert "modbus, opcua" in line


@settings(max_examples=25, deadline=None)
@given(
    port=st.one_of(st.integers(max_value=-1), st.integers(min_value=65536)),
    protocol=st.sampled_from(sorted(SERVE_PROTOCOLS)),
)
def test_tank_serve_refuses_a_port_out_of_range(port, protocol):
    done = cli("tank", "serve", "--protocol", protocol, f"--port={port}")
    assert_one_error_line(done, "smcjax: error: --port must be 0..65535")
    with pytest.raises(ConfigError, match="--port must be 0..65535"):
        open_server(protocol, SimProcess(), port=port)


@settings(max_examples=20, deadline=None, suppress_health_check=FUNCTION_SCOPED)
@given(stale_after=st.one_of(st.floats(max_value=0.0), st.just(math.inf), st.just(math.nan)))
def test_a_bad_staleness_limit_is_refused_whatever_the_backend(stale_after, gains_file, tmp_path):
    for url in ("sim", "opc.tcp://127.0.0.1:4840"):
        with pytest.raises(ConfigError, match="--stale-after"):
            open_io(url, stale_after=stale_after)
    log = tmp_path / "run.csv"
    done = cli(
        "tank", "run", "--gains", gains_file(), "--io", "opc.tcp://127.0.0.1:4840",
        f"--stale-after={stale_after!r}", "--log", log,
    )  # fmt: skip
    assert_one_error_line(done, "smcjax: error: --stale-after")
    assert not log.exists()


def test_without_asyncua_opc_ua_is_refused_in_one_line_naming_the_extra(
    monkeypatch, gains_file, tmp_path
):
    monkeypatch.setitem(sys.modules, "asyncua", None)  # `import asyncua` raises ImportError
    with pytest.raises(ConfigError, match=r"needs asyncua; install smcjax\[hardware\]"):
        open_io("opc.tcp://127.0.0.1:4840")
    done = cli("tank", "serve", "--protocol", "opcua", "--port", "0")
    assert_one_error_line(done, "needs asyncua", "smcjax[hardware]")
    log = tmp_path / "run.csv"
    url = "opc.tcp://[::1]:4840"
    done = cli("tank", "run", "--gains", gains_file(), "--io", url, "--log", log)
    assert_one_error_line(done, "--io opc.tcp needs asyncua", "smcjax[hardware]")
    assert not log.exists()


def test_a_server_without_the_namespace_is_not_reached(rig, monkeypatch):
    """A server without the rig's node map (here: the rig, asked for another namespace): the
    client is not connected, and says what is missing."""
    from smcjax.bridge.io import opcua

    monkeypatch.setattr(opcua, "NAMESPACE_URI", "urn:example:another-rig")
    client = OpcUaProcessIO("127.0.0.1", rig.port, timeout=1.0)
    try:
        with pytest.raises(ProcessIOError) as caught:
            client.connect()
    finally:
        client.close()
    message = str(caught.value)
    assert message.startswith(f"connecting to {url_of(rig)} failed: ")
    assert "no namespace urn:example:another-rig" in message
