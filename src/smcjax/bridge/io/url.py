"""``open_io(url)``: the process backend named by a URL.

========================  ===============================================================
URL                       backend
========================  ===============================================================
``sim``, ``sim:``,        the simulated rig in this Python process (:class:`.sim.SimIO`
``sim://``                around a :class:`.sim.SimProcess`)
``modbus://HOST:PORT``    a Modbus TCP server (:class:`.modbus.ModbusProcessIO`): ``smcjax
                          tank serve``, or a PLC or networked DAQ with the same register map
========================  ===============================================================

HOST is a host name, an IPv4 address or a bracketed IPv6 address, PORT 1 to 65535 (see
:func:`.modbus.parse_modbus_url`). Anything else is a :class:`~smcjax.ConfigError` whose
one-line message quotes the URL and lists the valid forms.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..._spec.errors import ConfigError
from ..._spec.text import quoted
from .base import IO_URLS, ProcessIO
from .modbus import DEFAULT_TIMEOUT_S, ModbusProcessIO, check_timeout, parse_modbus_url
from .sim import ProcessConfig, SimIO, SimProcess

#: The URL schemes :func:`open_io` knows.
IO_SCHEMES = ("sim", "modbus")
#: The spellings of the simulated rig's URL: it has no address.
SIM_URLS = ("sim", "sim:", "sim://")


@dataclass(frozen=True)
class IoAddress:
    """A parsed process URL: ``scheme`` (one of :data:`IO_SCHEMES`) and, for Modbus, where."""

    scheme: str
    host: str | None = None
    port: int | None = None


def parse_io_url(url: str) -> IoAddress:
    """Parse a process URL, ``sim`` (``sim:``, ``sim://``) or ``modbus://HOST:PORT``, without
    opening anything.

    Raises
    ------
    ConfigError
        An unknown scheme, an address after ``sim``, or a bad Modbus host or port: one line
        that quotes the URL (cut to a bounded length) and lists the valid forms.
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
    if not sep:
        raise ConfigError(f"--io {quoted(url)} is not a URL; valid: {IO_URLS}")
    raise ConfigError(f"--io {quoted(url)}: unknown scheme {quoted(scheme)}; valid: {IO_URLS}")


def _real_time() -> Callable[[], float]:
    origin = time.monotonic()
    return lambda: time.monotonic() - origin


def open_io(
    url: str | IoAddress,
    *,
    clock: Callable[[], float] | None = None,
    rig: ProcessConfig | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
) -> ProcessIO:
    """The process backend ``url`` names, ready for :class:`~smcjax.bridge.RealTimeLoop`.

    Nothing is connected yet: the loop calls ``connect()`` itself (and again after a loss).

    Parameters
    ----------
    url : str or IoAddress
        ``sim`` (also ``sim:``, ``sim://``) or ``modbus://HOST:PORT``.
    clock : callable, optional
        The simulated rig's time [s]: pass the loop's ``clock.now``, so that the rig runs at
        the loop's ``--speed`` and both start at 0 with the run. Default: real time from this
        call. Unused by Modbus (a served rig keeps its own time).
    rig : ProcessConfig, optional
        The simulated rig (default ``ProcessConfig()``). Unused by Modbus.
    timeout : float, optional
        Modbus connect and response timeout [wall s], a finite number > 0; checked for every
        URL, so that a bad value is refused before a run starts.

    Returns
    -------
    ProcessIO
        :class:`~smcjax.bridge.SimIO` or :class:`~smcjax.bridge.ModbusProcessIO`.

    Raises
    ------
    ConfigError
        A bad URL (see :func:`parse_io_url`), a bad timeout, or ``modbus://`` without
        pymodbus installed.
    """
    address = url if isinstance(url, IoAddress) else parse_io_url(url)
    timeout = check_timeout(timeout)
    if address.scheme == "sim":
        process = SimProcess(rig if rig is not None else ProcessConfig())
        return SimIO(process, clock if clock is not None else _real_time())
    try:
        return ModbusProcessIO(address.host, address.port, timeout=timeout)
    except ImportError:
        raise ConfigError("--io modbus needs pymodbus; install smcjax[hardware]") from None
