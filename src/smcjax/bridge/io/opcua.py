"""The simulated rig as an OPC UA server, and the loop's OPC UA client (asyncua).

``smcjax tank serve --protocol opcua`` runs :class:`TankOpcUaServer`: the rig of
:class:`~smcjax.bridge.io.served.ServedRig` (the same process, clock, status word and
settable faults as the Modbus server) behind the node map below. ``smcjax tank run --io
opc.tcp://HOST:PORT`` drives it through :class:`OpcUaProcessIO`. A PLC or gateway whose OPC
UA server has the same namespace and at least ``LevelCurrent``, ``ProcessTime`` and
``ValveCommand`` can replace the simulator unchanged.

Node map
--------
Namespace ``urn:smcjax:conical-tank`` (its index is the server's: a client looks it up by
its URI), under the object ``Objects/Tank``; every node id is a string,
``ns=<index>;s=Tank.<name>``. Analog values are ``AnalogItemType`` variables with the
properties ``EngineeringUnits`` (UNECE codes, as OPC UA Part 8 prescribes) and ``EURange``.

Process values (read-only, refreshed at every read and every ``tick``):

==================  =======  ======  ==================================================
name                type     unit    meaning
==================  =======  ======  ==================================================
LevelCurrent        Double   mA      level transmitter current as the DAQ reads it
                                     (4 empty, 20 at H; <= 3.6 or >= 21 failure, NE 43)
Level               Double   cm      the level the current stands for, clipped to
                                     [0, H]; quality Good for 3.8..20.5 mA (NE 43's
                                     measurement range), BadSensorFailure for a failure
                                     current, UncertainEngineeringUnitsExceeded between
Status              UInt16   -       bit 0 overflowing, 1 leak open, 2 sensor fault
                                     injected, 3 extra inflow injected
ProcessTime         Double   s       the rig's clock (the client's staleness check)
TrueLevel           Double   cm      true level (diagnostic: a real rig has no such value)
ValvePosition       Double   1       valve stem position, 0 closed, 1 fully open
Inflow              Double   cm3/s   inflow through the valve
Heartbeat           UInt32   -       the rig's integration steps
==================  =======  ======  ==================================================

Commands (read-write):

==================  =======  ======  ==================================================
ValveCommand        Double   mA      valve command to the I/P converter, 4 (closed) to
                                     20 (open); 4 (or ``--valve0``) at power-up; a write
                                     outside 4..20 or not a number is refused,
                                     BadOutOfRange
Watchdog            UInt32   -       the loop's step counter, written every step;
                                     ignored by the simulator (for a PLC's watchdog)
FaultSensorCurrent  Double   mA      simulation only: 0 none, else the transmitter reads
                                     this current (0 to 24)
FaultInflow         Double   cm3/s   simulation only: an extra inflow, 0 none
FaultLeak           Boolean  -       simulation only: true opens the leak now
FaultFreeze         Boolean  -       simulation only: true stops refreshing the process
                                     values (they keep their values and timestamps: stale
                                     data behind a live server)
FaultQuality        UInt32   -       simulation only: 0 none, else this StatusCode on
                                     every process value (a bad-quality drill)
==================  =======  ======  ==================================================

Quality: the process values are Good, except BadDeviceFailure while the rig cannot keep
up (``--speed`` too high for its dt), BadNoCommunication during an ``io`` fault (and
writes of ``ValveCommand`` are then refused with the same code), and ``FaultQuality``
while it is set. The client reads LevelCurrent, ProcessTime and Status with one Read
request and writes ValveCommand and Watchdog with one Write request: two round trips per
step, as over Modbus. Any quality other than Good (Uncertain included), a value that is not
a number, or a ProcessTime that has not advanced for ``stale_after`` wall seconds is a
:class:`~smcjax.bridge.ProcessIOError`, raised after the client has commanded the valve
closed (the server answers, so the command may still reach the valve); a reconnection
checks the values the same way before it counts. The loop's lost-process handling (valve
closed, retries with back-off, exit 3 after ``--lost-after``, every step logged) is then
the same as for a lost connection.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import math
import threading
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from ..._spec.text import quoted
from ..signals import (
    LOOP_HIGH_MA,
    LOOP_LOW_MA,
    NAMUR_SATURATION_HIGH_MA,
    NAMUR_SATURATION_LOW_MA,
    SAFE_VALVE_MA,
    is_namur_failure,
)
from .base import ProcessIOError
from .net import DEFAULT_TIMEOUT_S, check_timeout, parse_host_port_url, shown_host
from .served import ServedRig
from .sim import SENSOR_FAULT_RANGE_MA, SimProcess

NAMESPACE_URI = "urn:smcjax:conical-tank"
#: The browse name of the object that holds every variable, and the node ids' prefix.
OBJECT_NAME = "Tank"
#: The standard OPC UA port (IANA): ``tank serve --protocol opcua``'s default.
DEFAULT_PORT = 4840
#: How long the client accepts a ProcessTime that does not advance [wall s]
#: (``--stale-after``).
DEFAULT_STALE_AFTER_S = 1.0
#: The session the client asks for [ms]: a client that dies leaves its session behind for
#: this long at most.
SESSION_TIMEOUT_MS = 30_000

#: OPC UA Part 8's namespace of the UNECE Recommendation 20 unit codes.
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"
#: The units of the node map: display name -> (UNECE common code, description).
UNITS = {
    "mA": ("4K", "milliampere"),
    "cm": ("CMT", "centimetre"),
    "s": ("SEC", "second"),
    "cm3/s": ("2J", "cubic centimetre per second"),
    "1": ("C62", "one"),
}


def unece_unit_id(code: str) -> int:
    """The EUInformation ``UnitId`` of a UNECE common code: its ASCII bytes, big-endian (OPC
    UA Part 8, 5.6.3)."""
    unit_id = 0
    for char in code:
        unit_id = (unit_id << 8) | ord(char)
    return unit_id


@dataclass(frozen=True)
class NodeSpec:
    """One variable of the node map.

    Attributes
    ----------
    name : str
        Browse name; the node id is ``ns=<index>;s=Tank.<name>``.
    datatype : str
        ``Double``, ``UInt16``, ``UInt32`` or ``Boolean`` (an OPC UA built-in type).
    writable : bool
        Clients may write it.
    unit : str or None
        A key of :data:`UNITS` (an ``AnalogItemType`` with engineering units), or None.
    meaning : str
        What it holds (its Description attribute).
    """

    name: str
    datatype: str
    writable: bool
    unit: str | None
    meaning: str


#: The node map as data, in the order of the module docstring's tables.
NODE_MAP: tuple[NodeSpec, ...] = (
    NodeSpec("LevelCurrent", "Double", False, "mA", "level transmitter current (NAMUR NE 43)"),
    NodeSpec("Level", "Double", False, "cm", "the level the transmitter current stands for"),
    NodeSpec("Status", "UInt16", False, None, "0 overflowing, 1 leak, 2 sensor fault, 3 inflow"),
    NodeSpec("ProcessTime", "Double", False, "s", "the rig's clock"),
    NodeSpec("TrueLevel", "Double", False, "cm", "true level (diagnostic)"),
    NodeSpec("ValvePosition", "Double", False, "1", "valve stem position, 0 closed"),
    NodeSpec("Inflow", "Double", False, "cm3/s", "inflow through the valve"),
    NodeSpec("Heartbeat", "UInt32", False, None, "the rig's integration steps"),
    NodeSpec("ValveCommand", "Double", True, "mA", "valve command, 4 closed .. 20 open"),
    NodeSpec("Watchdog", "UInt32", True, None, "loop step counter (PLC watchdog)"),
    NodeSpec("FaultSensorCurrent", "Double", True, "mA", "sim: forced sensor current, 0 none"),
    NodeSpec("FaultInflow", "Double", True, "cm3/s", "sim: extra inflow, 0 none"),
    NodeSpec("FaultLeak", "Boolean", True, None, "sim: true opens the leak now"),
    NodeSpec("FaultFreeze", "Boolean", True, None, "sim: true stops refreshing the values"),
    NodeSpec("FaultQuality", "UInt32", True, None, "sim: a StatusCode on every value, 0 none"),
)
#: The variables the client reads every step, in the order of one Read request.
STEP_READ = ("LevelCurrent", "ProcessTime", "Status")
#: The variables the client writes every step, in the order of one Write request.
STEP_WRITE = ("ValveCommand", "Watchdog")


def node_id_string(name: str, namespace_index: int) -> str:
    """The node id of ``name`` as text: ``ns=<index>;s=Tank.<name>``."""
    return f"ns={namespace_index};s={OBJECT_NAME}.{name}"


def quiet_asyncua(level: int = logging.CRITICAL) -> None:
    """Keep asyncua's own log lines (tracebacks on disconnects, service faults) off the
    terminal, unless somebody has set the ``asyncua`` logger's level already: the bridge
    reports lost connections itself, in one line each."""
    logger = logging.getLogger("asyncua")
    if logger.level == logging.NOTSET:
        logger.setLevel(level)


def parse_opcua_url(url: str) -> tuple[str, int]:
    """``opc.tcp://HOST:PORT`` -> (host, port); HOST a name, an IPv4 or a bracketed IPv6
    address, PORT 1 to 65535. The rules and messages are the Modbus URL's (``net``)."""
    return parse_host_port_url(url, "opc.tcp")


def check_stale_after(stale_after: float) -> float:
    """``stale_after`` [wall s] if it is a finite number > 0 (``--stale-after``)."""
    return check_timeout(stale_after, "--stale-after")


def status_text(code: int, ua: Any) -> str:
    """A StatusCode as a message names it: its symbolic name (asyncua's ``ua``) and its hex
    value."""
    return f"{ua.StatusCode(code).name} (0x{code:08X})"


# ------------------------------------------------------------------------------- client
class _LoopThread:
    """An asyncio event loop in a daemon thread: the client's calls block on it for at most
    their timeout, and asyncua's background tasks (keep-alive, channel renewal) run there."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(
            target=self.loop.run_forever, name="smcjax-opcua-client", daemon=True
        )
        self.thread.start()

    def run(self, coroutine: Coroutine[Any, Any, Any], timeout: float) -> Any:
        future = asyncio.run_coroutine_threadsafe(coroutine, self.loop)
        try:
            return future.result(timeout)
        except concurrent.futures.TimeoutError:
            future.cancel()
            raise TimeoutError(f"no answer within {timeout:g} s") from None

    def stop(self) -> None:
        async def cancel_all() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        try:
            self.run(cancel_all(), 1.0)
        except Exception:  # a loop that cannot even cancel its tasks is dropped as it is
            pass
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(1.0)
        if not self.thread.is_alive():
            self.loop.close()


#: What a failed exchange with the server raises, besides asyncua's own UaError: a refused
#: or lost connection and a timeout (OSError, TimeoutError among them), a value the
#: resolver or a decoder refuses (ValueError), a closed loop or a missing namespace
#: (RuntimeError, ProcessIOError among them), a cancelled request.
_COMMUNICATION_ERRORS: tuple[type[BaseException], ...] = (
    OSError,
    ValueError,
    RuntimeError,
    asyncio.CancelledError,
    concurrent.futures.CancelledError,
)


class OpcUaProcessIO:
    """:class:`~smcjax.bridge.ProcessIO` over OPC UA (the node map above).

    Parameters
    ----------
    host, port : str, int
        The server, ``opc.tcp://HOST:PORT``.
    timeout : float
        Connect and response timeout of each request [s of wall time].
    stale_after : float
        The longest ProcessTime may stand still before the values count as stale [wall s].
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        timeout: float = DEFAULT_TIMEOUT_S,
        stale_after: float = DEFAULT_STALE_AFTER_S,
    ) -> None:
        # Imported once, here: an ImportError names the missing extra (open_io), and the
        # calls below never import again.
        import asyncua
        from asyncua.client.client import Client

        self._ua: Any = asyncua.ua
        self._client_class: Any = Client
        quiet_asyncua()
        self.host, self.port = host, int(port)
        self.description = f"opc.tcp://{shown_host(host)}:{self.port}"
        self.timeout = check_timeout(timeout)
        self.stale_after = check_stale_after(stale_after)
        self._thread: _LoopThread | None = None
        self._client: Any = None
        self._nodes: dict[str, Any] = {}
        self._counter = 0
        # Staleness is judged on this client's monotonic clock against the server's own
        # ProcessTime: no comparison of two hosts' clocks. Kept across reconnections, so
        # that a server whose values stay stuck cannot be reconnected to.
        self._process_time: float | None = None
        self._advanced_at = 0.0
        #: The values of the last step's Read request, by name.
        self.last_values: dict[str, Any] = {}

    # ------------------------------------------------------------- plumbing
    def _run(self, what: str, coroutine: Coroutine[Any, Any, Any], timeout: float) -> Any:
        ua = self._ua
        if self._thread is None:
            coroutine.close()
            raise ProcessIOError(f"{what} failed: not connected to {self.description}")
        try:
            return self._thread.run(coroutine, timeout)
        except (ua.UaError, *_COMMUNICATION_ERRORS) as exc:
            raise ProcessIOError(f"{what} failed: {_reason(exc)}") from exc

    def _session(self) -> None:
        """Open a session (a loop thread, the connection, the node ids) unless one is open."""
        if self._client is not None:
            return
        self.close()
        self._thread = _LoopThread()
        # Socket, hello, channel, session, activation, namespace array: a few round trips.
        self._client, self._nodes = self._run(
            f"connecting to {self.description}", self._open(), 8.0 * self.timeout + 1.0
        )

    def connect(self) -> None:
        self.close()
        self._session()
        self.read_step()  # a server that answers with bad or stale values is not reached

    async def _open(self) -> tuple[Any, dict[str, Any]]:
        client = self._client_class(self.description, timeout=self.timeout)
        client.session_timeout = SESSION_TIMEOUT_MS
        client.name = "smcjax tank run"
        await client.connect()
        try:
            namespaces = await client.get_namespace_array()
            if NAMESPACE_URI not in namespaces:
                raise ProcessIOError(
                    f"the server has no namespace {NAMESPACE_URI} (not `smcjax tank serve "
                    "--protocol opcua`, nor a server with its node map)"
                )
            index = namespaces.index(NAMESPACE_URI)
            nodes = {
                spec.name: client.get_node(node_id_string(spec.name, index)) for spec in NODE_MAP
            }
        except BaseException:
            await client.disconnect()
            raise
        return client, nodes

    def _unusable(self, message: str) -> ProcessIOError:
        """The error for values the loop cannot use, after commanding the valve closed.

        The server answers, so a write may still reach the valve: the loop closes the valve
        at any fault, and here it can do so on the rig itself rather than only in its log.
        """
        try:
            self._write(SAFE_VALVE_MA)
        except ProcessIOError:
            pass  # best effort: the error below is what counts
        return ProcessIOError(message)

    def _read(self, what: str, names: tuple[str, ...]) -> list[Any]:
        if self._client is None:
            raise ProcessIOError(f"{what} failed: not connected to {self.description}")
        nodes = [self._nodes[name] for name in names]
        results = self._run(what, self._client.read_attributes(nodes), 2.0 * self.timeout + 0.5)
        values = []
        for name, result in zip(names, results, strict=True):
            code = 0 if result.StatusCode is None else int(result.StatusCode.value)
            if code >> 30:  # the severity bits: 0 Good, 1 Uncertain, 2 and 3 Bad
                raise self._unusable(
                    f"{what} failed: the server's {name} has quality {status_text(code, self._ua)}"
                )
            value = None if result.Value is None else result.Value.Value
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise self._unusable(
                    f"{what} failed: the server's {name} is {quoted(value)}, not a number"
                )
            values.append(value)
        return values

    def _write(self, current_ma: float) -> None:
        ua = self._ua
        self._session()  # after a loss: the final command closing the valve reconnects
        self._counter = (self._counter + 1) & 0xFFFFFFFF
        values = [
            ua.DataValue(ua.Variant(float(current_ma), ua.VariantType.Double)),
            ua.DataValue(ua.Variant(self._counter, ua.VariantType.UInt32)),
        ]
        nodes = [self._nodes[name] for name in STEP_WRITE]
        self._run(
            "writing the valve command",
            self._client.write_values(nodes, values),
            2.0 * self.timeout + 0.5,
        )

    # ----------------------------------------------------------- ProcessIO
    def read_step(self) -> dict[str, Any]:
        """LevelCurrent, ProcessTime and Status in one Read, checked for quality and age.

        Values the loop cannot use (a quality other than Good, not a number, stale) raise
        :class:`~smcjax.bridge.ProcessIOError` after the valve has been commanded closed.
        """
        current, process_time, status = self._read("reading the process values", STEP_READ)
        now = time.monotonic()
        if self._process_time is None or process_time != self._process_time:
            self._process_time, self._advanced_at = process_time, now
        elif now - self._advanced_at > self.stale_after:
            raise self._unusable(
                f"stale values: the server's ProcessTime has stood at {process_time:.6g} s "
                f"for {now - self._advanced_at:.3g} wall s (--stale-after {self.stale_after:g})"
            )
        self.last_values = {"LevelCurrent": current, "ProcessTime": process_time, "Status": status}
        return self.last_values

    def read_sensor_ma(self) -> float:
        return float(self.read_step()["LevelCurrent"])

    def read_valve_ma(self) -> float:
        return float(self._read("reading the valve command", ("ValveCommand",))[0])

    def write_valve_ma(self, current_ma: float) -> None:
        if not math.isfinite(current_ma):
            current_ma = SAFE_VALVE_MA
        # The ValveCommand's EURange: the 4-20 mA loop (the server refuses anything else).
        self._write(min(max(current_ma, LOOP_LOW_MA), LOOP_HIGH_MA))

    def close(self) -> None:
        thread, client = self._thread, self._client
        self._thread, self._client, self._nodes = None, None, {}
        if thread is None:
            return
        try:
            if client is not None:
                thread.run(client.disconnect(), self.timeout)
        except (Exception, asyncio.CancelledError):  # closing a broken connection never raises
            pass
        finally:
            thread.stop()

    def __str__(self) -> str:
        return self.description


def _reason(exc: BaseException) -> str:
    """One line for a failed exchange: asyncua's status name, or the exception's text."""
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


# ------------------------------------------------------------------------------- server
class TankOpcUaServer(ServedRig):
    """The simulated rig behind the node map, served with asyncua.

    Parameters
    ----------
    process : SimProcess
        The rig; the server owns it from now on (only its event loop touches it).
    host, port : str, int
        Where to listen; port 0 picks a free port (see :attr:`port` once ready).
    speed : float
        Process time runs ``speed`` times faster than wall time.
    tick : float
        Wall seconds between background refreshes of the values (for subscriptions: every
        Read refreshes them anyway).
    max_wall_s : float
        The longest one update may integrate [wall s]. A rig that needs longer (its dt too
        small for ``speed``) cannot keep up: its values turn BadDeviceFailure and
        :meth:`serve_forever` raises :class:`~smcjax.bridge.ProcessTooSlowError`.
    """

    protocol = "OPC UA"

    def __init__(
        self,
        process: SimProcess,
        *,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        speed: float = 1.0,
        tick: float = 0.02,
        max_wall_s: float = 1.0,
    ) -> None:
        # Imported once: the serving code never imports again.
        import asyncua
        from asyncua.server.server import Server

        super().__init__(
            process, host=host, port=port, speed=speed, tick=tick, max_wall_s=max_wall_s
        )
        self._ua: Any = asyncua.ua
        self._server_class: Any = Server
        self.frozen = False
        self.forced_quality = 0
        self.namespace_index: int | None = None
        self._server: Any = None
        self._node_ids: dict[str, Any] = {}
        self._names: dict[Any, str] = {}

    # ------------------------------------------------------------ the values
    def quality(self) -> int:
        """The StatusCode of the process values now (0: Good)."""
        ua = self._ua
        if self.too_slow is not None:
            return ua.StatusCodes.BadDeviceFailure
        if not self.process.reachable():
            return ua.StatusCodes.BadNoCommunication
        return self.forced_quality

    def values(self) -> dict[str, tuple[Any, int]]:
        """Each process value with its own StatusCode, from the rig as it is now."""
        ua = self._ua
        process = self.process
        current = process.sensor_current()
        span = process.config.plant.H
        # The transmitter's NE 43 ranges as its quality: 3.8..20.5 mA is a measurement (a
        # level just outside the span included), <= 3.6 or >= 21 mA a failure, no level at
        # all, and the bands between them neither.
        if is_namur_failure(current):
            level_quality = ua.StatusCodes.BadSensorFailure
        elif not NAMUR_SATURATION_LOW_MA <= current <= NAMUR_SATURATION_HIGH_MA:
            level_quality = ua.StatusCodes.UncertainEngineeringUnitsExceeded
        else:
            level_quality = ua.StatusCodes.Good
        level = process.transmitter.level(current) if math.isfinite(current) else math.nan
        return {
            "LevelCurrent": (current, 0),
            "Level": (min(max(level, 0.0), span), level_quality),
            "Status": (self.status_word(), 0),
            "ProcessTime": (process.time, 0),
            "TrueLevel": (process.level, 0),
            "ValvePosition": (process.valve_position, 0),
            "Inflow": (process.valve_flow, 0),
            "Heartbeat": (process.updates & 0xFFFFFFFF, 0),
        }

    async def refresh(self) -> None:
        """Advance the rig and publish its values (none while ``FaultFreeze`` is set)."""
        ua = self._ua
        self.advance()
        if self.frozen or self._server is None:
            return
        forced = self.quality()
        stamp = datetime.now(UTC)
        for name, (value, own) in self.values().items():
            code = forced or own
            spec_type = getattr(ua.VariantType, _SPECS[name].datatype)
            variant = (
                ua.Variant(None, ua.VariantType.Null)
                if code >> 31  # a Bad value carries no value (OPC UA Part 4, 7.7.1)
                else ua.Variant(_typed(value, spec_type), spec_type)
            )
            await self._server.write_attribute_value(
                self._node_ids[name],
                # Positional: the status field's keyword differs between asyncua releases.
                ua.DataValue(variant, ua.StatusCode(code), stamp, stamp),
            )

    # ------------------------------------------------------- client requests
    async def _before_read(self, event: Any, dispatcher: Any) -> None:
        if not event.is_external:
            return
        if any(item.NodeId in self._names for item in event.request_params.NodesToRead):
            await self.refresh()

    def _refusal(self, name: str, value: Any) -> int | None:
        """The StatusCode that refuses writing ``value`` to ``name``, or None."""
        ua = self._ua
        if name in STEP_WRITE and not self.serving():
            # A rig that cannot keep up, or an injected io fault: the command does not reach
            # the device (as Modbus answers a device failure).
            return self.quality()
        if isinstance(value, bool) or not isinstance(value, int | float):
            return None  # another type: asyncua refuses it itself (BadTypeMismatch)
        if name == "ValveCommand" and not LOOP_LOW_MA <= value <= LOOP_HIGH_MA:
            return ua.StatusCodes.BadOutOfRange
        low, high = SENSOR_FAULT_RANGE_MA
        if name == "FaultSensorCurrent" and not low <= value <= high:
            return ua.StatusCodes.BadOutOfRange
        if name == "FaultInflow" and not (value >= 0.0 and math.isfinite(value)):
            return ua.StatusCodes.BadOutOfRange
        return None

    async def _before_write(self, event: Any, dispatcher: Any) -> None:
        ua = self._ua
        if not event.is_external:
            return
        for item in event.request_params.NodesToWrite:
            name = self._names.get(item.NodeId)
            if name is None or item.AttributeId != ua.AttributeIds.Value:
                continue
            data = item.Value
            if data.StatusCode is not None and not data.StatusCode.is_good():
                refusal = ua.StatusCodes.BadOutOfRange  # a command without a usable value
            else:
                refusal = self._refusal(name, None if data.Value is None else data.Value.Value)
            if refusal is not None:
                # The whole Write is refused (a service fault with this code), nothing stored.
                raise ua.UaStatusCodeError(refusal)

    async def _after_write(self, event: Any, dispatcher: Any) -> None:
        ua = self._ua
        if not event.is_external:
            return
        self.advance()  # the rig runs up to now on the command it had
        for item, result in zip(
            event.request_params.NodesToWrite, event.response_params, strict=False
        ):
            name = self._names.get(item.NodeId)
            if name is None or item.AttributeId != ua.AttributeIds.Value or not result.is_good():
                continue
            self._apply(name, item.Value.Value.Value)
        # No refresh here: the next Read (or tick) publishes what the command changed.

    def _apply(self, name: str, value: Any) -> None:
        if name == "ValveCommand":
            self.process.command_valve(float(value))
        elif name == "FaultSensorCurrent":
            self.set_sensor_fault(float(value) if value else None)
        elif name == "FaultInflow":
            self.set_inflow_fault(float(value) if value else None)
        elif name == "FaultLeak" and value:
            self.open_leak()
        elif name == "FaultFreeze":
            self.frozen = bool(value)
        elif name == "FaultQuality":
            self.forced_quality = int(value)

    # ------------------------------------------------------------- serving
    async def _build(self, server: Any) -> None:
        """The namespace, the Tank object and its variables with their units and ranges."""
        ua = self._ua
        index = await server.register_namespace(NAMESPACE_URI)
        self.namespace_index = index
        tank = await server.nodes.objects.add_object(
            ua.NodeId(OBJECT_NAME, index), ua.QualifiedName(OBJECT_NAME, index)
        )
        plant = self.process.config.plant
        daq = self.process.config.daq_input
        ranges = {
            "LevelCurrent": (LOOP_LOW_MA, LOOP_HIGH_MA),
            "Level": (0.0, plant.H),
            "ProcessTime": (0.0, math.inf),
            "TrueLevel": (0.0, plant.H),
            "ValvePosition": (0.0, 1.0),
            "Inflow": (0.0, plant.F_in_max),
            "ValveCommand": (LOOP_LOW_MA, LOOP_HIGH_MA),
            "FaultSensorCurrent": SENSOR_FAULT_RANGE_MA,
            "FaultInflow": (0.0, math.inf),
        }
        initial: dict[str, Any] = {name: value for name, (value, _) in self.values().items()}
        initial.update(
            ValveCommand=self.process.valve_command_ma,
            Watchdog=0,
            FaultSensorCurrent=0.0,
            FaultInflow=0.0,
            FaultLeak=False,
            FaultFreeze=False,
            FaultQuality=0,
        )
        for spec in NODE_MAP:
            node_id = ua.NodeId(f"{OBJECT_NAME}.{spec.name}", index)
            variant_type = getattr(ua.VariantType, spec.datatype)
            item = ua.AddNodesItem()
            item.RequestedNewNodeId = node_id
            item.BrowseName = ua.QualifiedName(spec.name, index)
            item.NodeClass = ua.NodeClass.Variable
            item.ParentNodeId = tank.nodeid
            item.ReferenceTypeId = ua.NodeId(ua.ObjectIds.HasComponent)
            item.TypeDefinition = ua.NodeId(
                ua.ObjectIds.AnalogItemType if spec.unit else ua.ObjectIds.BaseDataVariableType
            )
            access = ua.AccessLevel.CurrentRead.mask
            if spec.writable:
                access |= ua.AccessLevel.CurrentWrite.mask
            attributes = ua.VariableAttributes()
            attributes.DisplayName = ua.LocalizedText(spec.name)
            attributes.Description = ua.LocalizedText(spec.meaning)
            attributes.DataType = ua.NodeId(variant_type.value)
            attributes.Value = ua.Variant(_typed(initial[spec.name], variant_type), variant_type)
            attributes.ValueRank = ua.ValueRank.Scalar
            attributes.AccessLevel = attributes.UserAccessLevel = access
            item.NodeAttributes = attributes
            (result,) = await tank.session.add_nodes([item])
            result.StatusCode.check()
            node = server.get_node(node_id)
            if spec.unit is not None:
                code, description = UNITS[spec.unit]
                await node.add_property(
                    ua.NodeId(f"{OBJECT_NAME}.{spec.name}.EngineeringUnits", index),
                    ua.QualifiedName("EngineeringUnits", 0),
                    ua.EUInformation(
                        NamespaceUri=UNECE_NAMESPACE,
                        UnitId=unece_unit_id(code),
                        DisplayName=ua.LocalizedText(spec.unit),
                        Description=ua.LocalizedText(description),
                    ),
                )
                low, high = ranges[spec.name]
                await node.add_property(
                    ua.NodeId(f"{OBJECT_NAME}.{spec.name}.EURange", index),
                    ua.QualifiedName("EURange", 0),
                    ua.Range(Low=low, High=high),
                )
            if spec.name == "LevelCurrent":
                # What the DAQ input can return, past NE 43's failure limits (3.6, 21 mA).
                await node.add_property(
                    ua.NodeId(f"{OBJECT_NAME}.{spec.name}.InstrumentRange", index),
                    ua.QualifiedName("InstrumentRange", 0),
                    ua.Range(Low=daq.low, High=daq.high),
                )
            self._node_ids[spec.name] = node_id
            self._names[node_id] = spec.name

    async def serve_async(self, on_ready: Callable[[str, int], None] | None = None) -> None:
        """Serve until :meth:`stop` is called (or the task is cancelled)."""
        from asyncua.common.callback import CallbackType

        ua = self._ua
        quiet_asyncua()
        self.check_listenable()
        server = self._server_class()
        await server.init()
        server.set_endpoint(f"opc.tcp://{shown_host(self.host)}:{self.port}/")
        server.set_server_name("smcjax conical tank")
        # A lab rig on a local network, as the Modbus server: no certificates to manage.
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        await self._build(server)
        server.subscribe_server_callback(CallbackType.PreRead, self._before_read)
        server.subscribe_server_callback(CallbackType.PreWrite, self._before_write)
        server.subscribe_server_callback(CallbackType.PostWrite, self._after_write)
        try:
            await server.start()
        except OSError as exc:
            raise self.listen_error() from exc
        self._server = server
        if server.bserver is not None:  # the port it bound (port 0: a free one)
            self.port = int(server.bserver.port)
        try:
            await self.refresh()
            self.ready.set()
            if on_ready is not None:
                on_ready(self.host, self.port)
            await self._run_until_stopped(self.refresh)
        finally:
            self._server = None
            await server.stop()


_SPECS = {spec.name: spec for spec in NODE_MAP}


def _typed(value: Any, variant_type: Any) -> Any:
    """``value`` as the Python type of an OPC UA built-in type (Double, UInt16/32, Boolean)."""
    name = variant_type.name
    if name == "Double":
        return float(value)
    if name == "Boolean":
        return bool(value)
    return int(value)
