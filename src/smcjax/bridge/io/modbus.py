"""The simulated rig as a Modbus TCP server, and the loop's Modbus TCP client (pymodbus).

``smcjax tank serve`` runs :class:`TankModbusServer`: a :class:`~smcjax.bridge.SimProcess`
that advances its own simulated time (``speed`` times real time) behind the register map
below. ``smcjax tank run --io modbus://HOST:PORT`` drives it through
:class:`ModbusProcessIO`. A PLC or a networked DAQ that implements the same map (at least
input register 0 and holding register 0) can replace the simulator unchanged.

Register map
------------
Addresses are 0-based protocol addresses (add 30001 / 40001 for the traditional numbering).
Registers are unsigned 16-bit; the server answers any unit id (the client uses 1).

Input registers (function code 4, read-only):

====  =================  =========================================================
addr  name               meaning
====  =================  =========================================================
0     LEVEL_UA           level transmitter current as the DAQ reads it [uA]
                         (4000 = empty, 20000 = H; <= 3600 or >= 21000 = failure)
1     STATUS             bit 0 tank overflowing, bit 1 leak open, bit 2 sensor fault
                         injected, bit 3 extra inflow injected
2     TIME_MS_HI         process time [ms], high word of an unsigned 32-bit value
3     TIME_MS_LO         process time [ms], low word
4     LEVEL_TRUE_CCM     true level [0.01 cm] (diagnostic: a real rig has no such value)
5     VALVE_POS          valve stem position [1e-4] (0 closed, 10000 fully open)
6     INFLOW_DCM3S       inflow through the valve [0.1 cm^3/s]
7     HEARTBEAT          counts the process's integration steps, wraps at 65536
====  =================  =========================================================

Holding registers (function code 3 to read, 6 or 16 to write):

====  =================  =========================================================
addr  name               meaning
====  =================  =========================================================
0     VALVE_UA           valve command to the I/P converter [uA] (4000 closed, 20000
                         open); 4000 at power-up
1     WATCHDOG           the loop writes its step counter here every step; the
                         simulator ignores it (for a PLC's communication watchdog)
2     FAULT_SENSOR_UA    simulation only: 0 = no fault, else the transmitter reads this
                         current [uA] (e.g. 2000, a broken wire)
3     FAULT_INFLOW_DCM3S simulation only: an extra inflow [0.1 cm^3/s] (0 = none)
4     FAULT_LEAK         simulation only: 1 opens the leak now, 0 leaves it as configured
====  =================  =========================================================

The client writes VALVE_UA and WATCHDOG together with one function-16 request and reads the
eight input registers with one function-4 request: two round trips per step.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from ..signals import SAFE_VALVE_MA
from .base import ProcessIOError
from .net import DEFAULT_TIMEOUT_S, check_timeout, parse_host_port_url, shown_host
from .served import ServedRig
from .sim import SimProcess

# Input registers.
IR_LEVEL_UA = 0
IR_STATUS = 1
IR_TIME_MS_HI = 2
IR_TIME_MS_LO = 3
IR_LEVEL_TRUE_CCM = 4
IR_VALVE_POS = 5
IR_INFLOW_DCM3S = 6
IR_HEARTBEAT = 7
INPUT_REGISTER_COUNT = 8
# Holding registers.
HR_VALVE_UA = 0
HR_WATCHDOG = 1
HR_FAULT_SENSOR_UA = 2
HR_FAULT_INFLOW_DCM3S = 3
HR_FAULT_LEAK = 4
HOLDING_REGISTER_COUNT = 5

#: The register map as data: (table, address, name, unit, meaning).
REGISTER_MAP: tuple[tuple[str, int, str, str, str], ...] = (
    ("input", IR_LEVEL_UA, "LEVEL_UA", "uA", "level transmitter current, as the DAQ reads it"),
    ("input", IR_STATUS, "STATUS", "bits", "0 overflowing, 1 leak, 2 sensor fault, 3 inflow"),
    ("input", IR_TIME_MS_HI, "TIME_MS_HI", "ms", "process time, high word (uint32)"),
    ("input", IR_TIME_MS_LO, "TIME_MS_LO", "ms", "process time, low word"),
    ("input", IR_LEVEL_TRUE_CCM, "LEVEL_TRUE_CCM", "0.01 cm", "true level (diagnostic)"),
    ("input", IR_VALVE_POS, "VALVE_POS", "1e-4", "valve stem position, 0 closed"),
    ("input", IR_INFLOW_DCM3S, "INFLOW_DCM3S", "0.1 cm^3/s", "inflow through the valve"),
    ("input", IR_HEARTBEAT, "HEARTBEAT", "count", "process integration steps, wraps"),
    ("holding", HR_VALVE_UA, "VALVE_UA", "uA", "valve command, 4000 closed .. 20000 open"),
    ("holding", HR_WATCHDOG, "WATCHDOG", "count", "loop step counter (PLC watchdog)"),
    ("holding", HR_FAULT_SENSOR_UA, "FAULT_SENSOR_UA", "uA", "sim: forced sensor current"),
    ("holding", HR_FAULT_INFLOW_DCM3S, "FAULT_INFLOW_DCM3S", "0.1 cm^3/s", "sim: extra inflow"),
    ("holding", HR_FAULT_LEAK, "FAULT_LEAK", "0/1", "sim: 1 opens the leak now"),
)

DEFAULT_DEVICE_ID = 1


def _u16(value: float) -> int:
    """Round and clip to an unsigned 16-bit register."""
    if not math.isfinite(value):
        return 0
    return min(max(round(value), 0), 0xFFFF)


def quiet_pymodbus(level: int = logging.CRITICAL) -> None:
    """Keep pymodbus's own log lines (tracebacks on disconnects) off the terminal.

    Only if nobody has set the ``pymodbus`` logger's level already: the bridge reports lost
    connections itself, in one line each.
    """
    logger = logging.getLogger("pymodbus")
    if logger.level == logging.NOTSET:
        logger.setLevel(level)


def parse_modbus_url(url: str) -> tuple[str, int]:
    """``modbus://HOST:PORT`` -> (host, port); HOST a name, an IPv4 or a bracketed IPv6 address.

    Anything else is a :class:`ConfigError` with one line that names the problem (the URL
    quoted, cut to a bounded length); the rules are those of every networked URL (``net``).
    """
    return parse_host_port_url(url, "modbus")


class ModbusProcessIO:
    """:class:`~smcjax.bridge.ProcessIO` over Modbus TCP (the register map above).

    Parameters
    ----------
    host, port : str, int
        The server.
    timeout : float
        Connect and response timeout [s of wall time].
    device_id : int
        Modbus unit id.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        timeout: float = DEFAULT_TIMEOUT_S,
        device_id: int = DEFAULT_DEVICE_ID,
    ) -> None:
        from pymodbus.client import ModbusTcpClient

        quiet_pymodbus()
        self.host, self.port, self.device_id = host, int(port), device_id
        self.description = f"modbus://{shown_host(host)}:{port}"
        # pymodbus's own retries would block the loop for several timeouts; the loop retries
        # with its own back-off instead.
        self._client = ModbusTcpClient(
            host, port=self.port, timeout=check_timeout(timeout), retries=0
        )
        self._counter = 0
        self.last_input_registers: list[int] = []

    def _call(self, what: str, function: Callable[[], Any]) -> Any:
        from pymodbus.exceptions import ModbusException

        try:
            response = function()
        except (ModbusException, OSError, ValueError) as exc:
            self._client.close()
            raise ProcessIOError(f"{what} failed: {exc}") from exc
        if response is None or response.isError():
            raise ProcessIOError(f"{what} failed: the server answered {response}")
        return response

    def connect(self) -> None:
        try:
            ok = self._client.connect()
        except (OSError, ValueError) as exc:  # ValueError: a name the resolver refuses
            raise ProcessIOError(f"cannot connect to {self.description}: {exc}") from exc
        if not ok:
            raise ProcessIOError(f"cannot connect to {self.description}")

    def read_inputs(self) -> list[int]:
        """All eight input registers."""
        response = self._call(
            "reading the input registers",
            lambda: self._client.read_input_registers(
                0, count=INPUT_REGISTER_COUNT, device_id=self.device_id
            ),
        )
        registers = list(response.registers)
        if len(registers) < 1:
            raise ProcessIOError("reading the input registers failed: empty answer")
        self.last_input_registers = registers
        return registers

    def read_sensor_ma(self) -> float:
        return self.read_inputs()[IR_LEVEL_UA] / 1000.0

    def read_valve_ma(self) -> float:
        response = self._call(
            "reading the valve command",
            lambda: self._client.read_holding_registers(
                HR_VALVE_UA, count=1, device_id=self.device_id
            ),
        )
        return response.registers[0] / 1000.0

    def write_valve_ma(self, current_ma: float) -> None:
        if not math.isfinite(current_ma):
            current_ma = SAFE_VALVE_MA
        self._counter = (self._counter + 1) & 0xFFFF
        values = [_u16(current_ma * 1000.0), self._counter]
        self._call(
            "writing the valve command",
            lambda: self._client.write_registers(HR_VALVE_UA, values, device_id=self.device_id),
        )

    def write_holding(self, address: int, value: int) -> None:
        """Write one holding register (e.g. a simulation-only fault register)."""
        self._call(
            f"writing holding register {address}",
            lambda: self._client.write_register(address, _u16(value), device_id=self.device_id),
        )

    def close(self) -> None:
        try:
            self._client.close()
        except Exception:  # closing a broken socket must never raise
            pass


class TankModbusServer(ServedRig):
    """The simulated rig behind the register map, served with pymodbus.

    Parameters
    ----------
    process : SimProcess
        The rig; the server owns it from now on (only its event loop touches it).
    host, port : str, int
        Where to listen; port 0 picks a free port (see :attr:`port` once ready).
    speed : float
        Process time runs ``speed`` times faster than wall time.
    tick : float
        Wall seconds between background updates of the process when nobody asks.
    max_wall_s : float
        The longest one update may integrate [wall s]. A rig that needs longer (its dt too
        small for ``speed``) cannot keep up: requests get a device-failure answer and
        :meth:`serve_forever` raises :class:`~smcjax.bridge.ProcessTooSlowError`.
    """

    protocol = "Modbus"

    def __init__(
        self,
        process: SimProcess,
        *,
        host: str = "127.0.0.1",
        port: int = 5020,
        speed: float = 1.0,
        tick: float = 0.02,
        max_wall_s: float = 1.0,
    ) -> None:
        super().__init__(
            process, host=host, port=port, speed=speed, tick=tick, max_wall_s=max_wall_s
        )

    def _input_registers(self) -> list[int]:
        process = self.process
        ms = int(max(process.time, 0.0) * 1000.0) & 0xFFFFFFFF
        return [
            _u16(process.sensor_current() * 1000.0),
            self.status_word(),
            ms >> 16,
            ms & 0xFFFF,
            _u16(process.level * 100.0),
            _u16(process.valve_position * 10000.0),
            _u16(process.valve_flow * 10.0),
            process.updates & 0xFFFF,
        ]

    def _apply_write(self, address: int, values: list[int]) -> None:
        for offset, value in enumerate(values):
            register = address + offset
            if register == HR_VALVE_UA:
                self.process.command_valve(value / 1000.0)
            elif register == HR_FAULT_SENSOR_UA:
                self.set_sensor_fault(value / 1000.0 if value else None)
            elif register == HR_FAULT_INFLOW_DCM3S:
                self.set_inflow_fault(value / 10.0 if value else None)
            elif register == HR_FAULT_LEAK and value:
                self.open_leak()

    async def _action(
        self,
        function_code: int,
        start_address: int,
        address: int,
        count: int,
        registers: list[int],
        set_values: list[int] | list[bool] | None,
    ) -> Any:
        from pymodbus.constants import ExcCodes

        if not self.serving():
            # A rig that cannot keep up, or an injected io fault: the device does not serve.
            return ExcCodes.DEVICE_FAILURE
        if function_code == 4:
            values = self._input_registers()
            registers[: len(values)] = values
        elif set_values is not None and function_code in (6, 16, 23):
            self._apply_write(address, [int(v) for v in set_values])
        return None

    # ------------------------------------------------------------- serving
    def _device(self) -> Any:
        from pymodbus.simulator import DataType, SimData, SimDevice

        bits = [SimData(0, count=16, values=False, datatype=DataType.BITS)]
        holding = [0] * HOLDING_REGISTER_COUNT
        holding[HR_VALVE_UA] = _u16(self.process.valve_command_ma * 1000.0)
        # id 0: answer every unit id, as a single-device gateway does.
        return SimDevice(
            id=0,
            simdata=(
                list(bits),
                [SimData(0, count=16, values=False, datatype=DataType.BITS)],
                [SimData(0, values=holding, datatype=DataType.REGISTERS)],
                [SimData(0, count=INPUT_REGISTER_COUNT, values=0, datatype=DataType.REGISTERS)],
            ),
            action=self._action,
        )

    async def serve_async(self, on_ready: Callable[[str, int], None] | None = None) -> None:
        """Serve until :meth:`stop` is called (or the task is cancelled)."""
        from pymodbus.server import ModbusTcpServer

        quiet_pymodbus()
        server = ModbusTcpServer(self._device(), address=(self.host, self.port))
        try:
            await server.serve_forever(background=True)
        except RuntimeError as exc:
            raise self.listen_error() from exc
        sockets = getattr(server.transport, "sockets", None) or []
        if sockets:
            self.port = int(sockets[0].getsockname()[1])
        self.ready.set()
        if on_ready is not None:
            on_ready(self.host, self.port)
        try:
            await self._run_until_stopped()
        finally:
            await server.shutdown()
