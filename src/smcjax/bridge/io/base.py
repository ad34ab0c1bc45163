"""What the real-time loop needs from a process, and how a process fails.

A backend (:mod:`.sim`: the simulated rig in the same Python process; :mod:`.modbus`: a
Modbus TCP server; :mod:`.opcua`: an OPC UA server; either the simulated rig served by
``smcjax tank serve`` or a PLC) implements :class:`ProcessIO`;
:func:`smcjax.bridge.open_io` picks one by its URL. A backend reports every failure to
reach the process, whatever the protocol calls it (a timeout, a lost connection, a bad
quality code, stale values), as :class:`ProcessIOError`: the loop handles them all alike.
"""

from __future__ import annotations

from typing import Protocol

#: The process URLs :func:`smcjax.bridge.open_io` takes, as the one-line messages list them.
IO_URLS = "sim, modbus://HOST:PORT, opc.tcp://HOST:PORT (PORT 1..65535)"


class ProcessIOError(RuntimeError):
    """The process could not be read or written (timeout, lost connection, dead card)."""


class ProcessTooSlowError(RuntimeError):
    """The simulated process cannot integrate as fast as its clock runs (``--speed``, dt)."""


class ProcessIO(Protocol):
    """What the real-time loop needs from a process, simulated or remote.

    Every method but :meth:`close` may raise :class:`ProcessIOError`.
    """

    description: str

    def connect(self) -> None:
        """(Re)open the connection."""

    def read_sensor_ma(self) -> float:
        """The level transmitter's current as the DAQ reads it [mA]."""

    def read_valve_ma(self) -> float:
        """The valve command the process currently holds [mA] (for a bumpless start)."""

    def write_valve_ma(self, current_ma: float) -> None:
        """Send the valve command [mA]."""

    def close(self) -> None:
        """Release the connection; never raises."""
