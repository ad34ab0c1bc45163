"""``open_io(url)``: the process backend named by a URL; ``open_server(protocol)``: the
simulated rig behind a protocol.

========================  ===============================================================
URL                       backend
========================  ===============================================================
``sim``, ``sim:``,        the simulated rig in this Python process (:class:`.sim.SimIO`
``sim://``                around a :class:`.sim.SimProcess`)
``modbus://HOST:PORT``    a Modbus TCP server (:class:`.modbus.ModbusProcessIO`): ``smcjax
                          tank serve``, or a PLC or networked DAQ with the same register map
``opc.tcp://HOST:PORT``   an OPC UA server (:class:`.opcua.OpcUaProcessIO`): ``smcjax tank
                          serve --protocol opcua``, or a PLC or gateway with the node map
========================  ===============================================================

HOST is a host name, an IPv4 address or a bracketed IPv6 address, PORT 1 to 65535 (see
:func:`.net.parse_host_port_url`). Anything else is a :class:`~smcjax.ConfigError` whose
one-line message quotes the URL and lists the valid forms. The protocol packages (pymodbus,
asyncua: the ``hardware`` extra) are imported only when their backend is opened.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..._spec.errors import ConfigError
from ..._spec.text import quoted
from .base import IO_URLS, ProcessIO
from .modbus import ModbusProcessIO, parse_modbus_url
from .net import DEFAULT_TIMEOUT_S, check_timeout
from .opcua import (
    DEFAULT_STALE_AFTER_S,
    OpcUaProcessIO,
    check_stale_after,
    parse_opcua_url,
)
from .served import ServedRig
from .sim import ProcessConfig, SimIO, SimProcess

#: The URL schemes :func:`open_io` knows.
IO_SCHEMES = ("sim", "modbus", "opc.tcp")
#: The spellings of the simulated rig's URL: it has no address.
SIM_URLS = ("sim", "sim:", "sim://")
#: The protocols :func:`open_server` (``smcjax tank serve --protocol``) serves the rig with,
#: and the port each listens on by default.
SERVE_PROTOCOLS = {"modbus": 5020, "opcua": 4840}
#: The package each networked backend needs: all of them in the ``hardware`` extra.
PACKAGES = {"modbus": "pymodbus", "opc.tcp": "asyncua", "opcua": "asyncua"}


@dataclass(frozen=True)
class IoAddress:
    """A parsed process URL: ``scheme`` (one of :data:`IO_SCHEMES`) and, over a network,
    where."""

    scheme: str
    host: str | None = None
    port: int | None = None


def parse_io_url(url: str) -> IoAddress:
    """Parse a process URL, ``sim`` (``sim:``, ``sim://``), ``modbus://HOST:PORT`` or
    ``opc.tcp://HOST:PORT``, without opening anything.

    Raises
    ------
    ConfigError
        An unknown scheme, an address after ``sim``, or a bad host or port: one line that
        quotes the URL (cut to a bounded length) and lists the valid forms.
    """
    if not isinstance(url, str):
        raise ConfigError(f"--io {quoted(url)} is not a URL; valid: {IO_URLS}")
    if url in SIM_URLS:
        return IoAddress("sim")
    scheme, sep, _ = url.partition(":")
    if scheme == "sim":
        raise ConfigError(
            f"--io {quoted(url)}: the simulated rig takes no address; valid: {', '.join(SIM_URLS)}"
        )
    if scheme == "modbus":
        host, port = parse_modbus_url(url)
        return IoAddress("modbus", host, port)
    if scheme == "opc.tcp":
        host, port = parse_opcua_url(url)
        return IoAddress("opc.tcp", host, port)
    if not sep:
        raise ConfigError(f"--io {quoted(url)} is not a URL; valid: {IO_URLS}")
    raise ConfigError(f"--io {quoted(url)}: unknown scheme {quoted(scheme)}; valid: {IO_URLS}")


def _real_time() -> Callable[[], float]:
    origin = time.monotonic()
    return lambda: time.monotonic() - origin


def _missing(what: str, key: str) -> ConfigError:
    return ConfigError(f"{what} needs {PACKAGES[key]}; install smcjax[hardware]")


def open_io(
    url: str | IoAddress,
    *,
    clock: Callable[[], float] | None = None,
    rig: ProcessConfig | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    stale_after: float = DEFAULT_STALE_AFTER_S,
) -> ProcessIO:
    """The process backend ``url`` names, ready for :class:`~smcjax.bridge.RealTimeLoop`.

    Nothing is connected yet: the loop calls ``connect()`` itself (and again after a loss).

    Parameters
    ----------
    url : str or IoAddress
        ``sim`` (also ``sim:``, ``sim://``), ``modbus://HOST:PORT`` or
        ``opc.tcp://HOST:PORT``.
    clock : callable, optional
        The simulated rig's time [s]: pass the loop's ``clock.now``, so that the rig runs at
        the loop's ``--speed`` and both start at 0 with the run. Default: real time from this
        call. Unused over a network (a served rig keeps its own time).
    rig : ProcessConfig, optional
        The simulated rig (default ``ProcessConfig()``). Unused over a network.
    timeout : float, optional
        Connect and response timeout of a networked process [wall s], a finite number > 0;
        checked for every URL, so that a bad value is refused before a run starts.
    stale_after : float, optional
        OPC UA: how long the server's ProcessTime may stand still before its values count
        as stale [wall s], a finite number > 0; checked for every URL.

    Returns
    -------
    ProcessIO
        :class:`~smcjax.bridge.SimIO`, :class:`~smcjax.bridge.ModbusProcessIO` or
        :class:`~smcjax.bridge.OpcUaProcessIO`.

    Raises
    ------
    ConfigError
        A bad URL (see :func:`parse_io_url`), a bad timeout or staleness limit, or a
        networked URL without its package installed.
    """
    address = url if isinstance(url, IoAddress) else parse_io_url(url)
    timeout = check_timeout(timeout)
    stale_after = check_stale_after(stale_after)
    if address.scheme == "sim":
        process = SimProcess(rig if rig is not None else ProcessConfig())
        return SimIO(process, clock if clock is not None else _real_time())
    try:
        if address.scheme == "opc.tcp":
            return OpcUaProcessIO(
                address.host, address.port, timeout=timeout, stale_after=stale_after
            )
        return ModbusProcessIO(address.host, address.port, timeout=timeout)
    except ImportError:
        raise _missing(f"--io {address.scheme}", address.scheme) from None


def check_protocol(protocol: str) -> str:
    """``protocol`` if :func:`open_server` serves it (:data:`SERVE_PROTOCOLS`), else a
    one-line ConfigError that quotes it and lists the valid ones."""
    if protocol not in SERVE_PROTOCOLS:
        raise ConfigError(
            f"--protocol {quoted(protocol)} is not one of {', '.join(SERVE_PROTOCOLS)}"
        )
    return protocol


def open_server(
    protocol: str,
    process: SimProcess,
    *,
    host: str = "127.0.0.1",
    port: int | None = None,
    speed: float = 1.0,
) -> ServedRig:
    """The simulated rig behind ``protocol`` (``modbus`` or ``opcua``), not serving yet.

    Parameters
    ----------
    protocol : str
        One of :data:`SERVE_PROTOCOLS`.
    process : SimProcess
        The rig; the server owns it from now on.
    host : str
        The address to listen on.
    port : int, optional
        0 to 65535 (0: a free one); default the protocol's (:data:`SERVE_PROTOCOLS`).
    speed : float
        Process time runs ``speed`` times faster than wall time.

    Returns
    -------
    ServedRig
        :class:`~smcjax.bridge.TankModbusServer` or :class:`~smcjax.bridge.TankOpcUaServer`:
        ``serve_forever()`` or ``start_thread()`` serves it.

    Raises
    ------
    ConfigError
        An unknown protocol, a port outside 0..65535, or the protocol's package missing.
    """
    protocol = check_protocol(protocol)
    port = SERVE_PROTOCOLS[protocol] if port is None else port
    if not 0 <= port < 65536:
        raise ConfigError(f"--port must be 0..65535, got {port}")
    try:
        if protocol == "opcua":
            import asyncua  # noqa: F401 - fail here, not once serving

            from .opcua import TankOpcUaServer

            return TankOpcUaServer(process, host=host, port=port, speed=speed)
        import pymodbus  # noqa: F401

        from .modbus import TankModbusServer

        return TankModbusServer(process, host=host, port=port, speed=speed)
    except ImportError:
        raise _missing(f"tank serve --protocol {protocol}", protocol) from None
