"""The simulated rig behind a network protocol: what ``smcjax tank serve`` does whatever the
protocol.

:class:`ServedRig` owns a :class:`~smcjax.bridge.SimProcess` that advances its own simulated
time (``speed`` times real time), the status word, and the simulation-only faults a client
may set (a forced transmitter current, an extra inflow, a leak opened now). A protocol
(:class:`~smcjax.bridge.TankModbusServer`, :class:`~smcjax.bridge.TankOpcUaServer`)
implements :meth:`ServedRig.serve_async` on top of it: the register map or the node map
is the protocol's, the rig and its faults are the same on both.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import replace

from ..._spec.errors import ConfigError
from ..loop import ScaledClock
from .base import ProcessTooSlowError
from .sim import Fault, SimProcess, with_leak

# The status word's bits (Modbus input register 1, the OPC UA Status variable).
STATUS_OVERFLOWING = 1 << 0
STATUS_LEAK_OPEN = 1 << 1
STATUS_SENSOR_FAULT = 1 << 2
STATUS_EXTRA_INFLOW = 1 << 3


class ServedRig:
    """The simulated rig as a server sees it: its clock, status word and settable faults.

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
        small for ``speed``) cannot keep up: requests are refused and :meth:`serve_forever`
        raises :class:`~smcjax.bridge.ProcessTooSlowError`.
    """

    #: The protocol's name, for messages and thread names.
    protocol = "served"

    def __init__(
        self,
        process: SimProcess,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        speed: float = 1.0,
        tick: float = 0.02,
        max_wall_s: float = 1.0,
    ) -> None:
        self.clock = ScaledClock(speed)
        self.process = process
        self.host, self.port, self.speed, self.tick = host, int(port), self.clock.speed, tick
        self.max_wall_s = float(max_wall_s)
        self.too_slow: ProcessTooSlowError | None = None
        self._leak_forced = False
        self._sensor_fault: Fault | None = None
        self._inflow_fault: Fault | None = None
        self._base_faults = list(process.faults)
        self.ready = threading.Event()
        self._stop: threading.Event | None = None

    # ----------------------------------------------------------- process side
    def process_time(self) -> float:
        """Process time since the server was made [s]."""
        return self.clock.now()

    def advance(self) -> None:
        """Integrate up to the process time; once too slow, the rig's time stands still."""
        if self.too_slow is not None:
            return
        target = self.process_time()
        behind = target - self.process.time
        deadline = time.perf_counter() + self.max_wall_s
        if not self.process.advance_to(target, wall_deadline=deadline):
            self.too_slow = ProcessTooSlowError(
                f"the simulated rig cannot keep up: {behind:.3g} s of process time at "
                f"dt = {self.process.config.dt:g} s took over {self.max_wall_s:g} wall s to "
                f"integrate (speed {self.speed:g}); lower --speed or use a longer dt"
            )

    def serving(self) -> bool:
        """Advance, then True unless the rig cannot keep up or an ``io`` fault is active."""
        self.advance()
        return self.too_slow is None and self.process.reachable()

    def status_word(self) -> int:
        """The status bits: overflowing, leak open, sensor fault, extra inflow."""
        process = self.process
        status = 0
        if process.overflowed and process.level >= process.config.plant.H - 1e-9:
            status |= STATUS_OVERFLOWING
        if process.leak_open():
            status |= STATUS_LEAK_OPEN
        if process.fault_value("sensor") is not None:
            status |= STATUS_SENSOR_FAULT
        if process.fault_value("inflow") is not None:
            status |= STATUS_EXTRA_INFLOW
        return status

    # ------------------------------------------------------- settable faults
    def set_sensor_fault(self, current_ma: float | None) -> None:
        """From now on the transmitter reads ``current_ma`` [mA]; None ends the fault."""
        now = self.process.time
        self._sensor_fault = (
            None if current_ma is None else Fault("sensor", start=now, value=current_ma)
        )
        self._apply_faults()

    def set_inflow_fault(self, inflow: float | None) -> None:
        """From now on an extra ``inflow`` [cm^3/s] flows in; None ends the fault."""
        self._inflow_fault = (
            None if inflow is None else Fault("inflow", start=self.process.time, value=inflow)
        )
        self._apply_faults()

    def open_leak(self) -> None:
        """Open the leak now (:func:`~smcjax.bridge.with_leak`'s rule); once only."""
        if self._leak_forced:
            return
        self._leak_forced = True
        process = self.process
        plant = with_leak(process.config.plant, start=process.time)
        process.config = replace(process.config, plant=plant)

    def _apply_faults(self) -> None:
        # Client-set faults come before the scheduled ones, so they win while set.
        self.process.faults = [
            fault for fault in (self._sensor_fault, self._inflow_fault) if fault is not None
        ] + self._base_faults

    # ------------------------------------------------------------- serving
    def listen_error(self) -> ConfigError:
        """The one-line error of an address this host cannot listen on."""
        return ConfigError(
            f"cannot listen on {self.host}:{self.port} (in use or not an address here)"
        )

    def check_listenable(self) -> None:
        """Bind the address once and let it go: a server whose start-up takes seconds (OPC
        UA's address space) refuses a port in use at once, not after them. The real bind
        later is checked again; asyncio's servers, like this, set SO_REUSEADDR."""
        if self.port == 0:
            return
        try:
            infos = socket.getaddrinfo(
                self.host, self.port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
            )
            for family, kind, proto, _, address in infos:
                with socket.socket(family, kind, proto) as probe:
                    probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                    probe.bind(address)
        except OSError as exc:
            raise self.listen_error() from exc

    async def serve_async(self, on_ready: Callable[[str, int], None] | None = None) -> None:
        """Serve until :meth:`stop` is called (or the task is cancelled): the protocol's."""
        raise NotImplementedError

    def _stop_requested(self) -> bool:
        return self._stop is not None and self._stop.is_set()

    async def _run_until_stopped(self, refresh: Callable[[], object] | None = None) -> None:
        """Advance the rig every ``tick`` until stopped; raise once it cannot keep up."""
        while not self._stop_requested():
            self.advance()
            if self.too_slow is not None:
                raise self.too_slow
            if refresh is not None:
                result = refresh()
                if asyncio.iscoroutine(result):
                    await result
            await asyncio.sleep(self.tick)

    def serve_forever(
        self,
        stop: threading.Event | None = None,
        on_ready: Callable[[str, int], None] | None = None,
    ) -> None:
        """Run the server in this thread until ``stop`` is set."""
        self._stop = stop if stop is not None else threading.Event()
        asyncio.run(self.serve_async(on_ready))

    def start_thread(self, timeout: float = 10.0) -> threading.Thread:
        """Serve from a daemon thread; returns once listening (tests and notebooks)."""
        self._stop = threading.Event()
        errors: list[BaseException] = []

        def target() -> None:
            try:
                asyncio.run(self.serve_async())
            except BaseException as exc:  # reported to the caller below
                errors.append(exc)
                self.ready.set()

        thread = threading.Thread(target=target, name=f"smcjax-tank-{self.protocol}", daemon=True)
        thread.start()
        if not self.ready.wait(timeout):
            raise RuntimeError(f"the {self.protocol} server did not start in time")
        if errors:
            raise errors[0]
        self._thread = thread
        return thread

    def stop(self, timeout: float = 5.0) -> None:
        """Stop serving (from any thread) and wait for a thread started by start_thread."""
        if self._stop is not None:
            self._stop.set()
        thread = getattr(self, "_thread", None)
        if thread is not None:
            thread.join(timeout)
