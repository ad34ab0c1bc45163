"""The settings of a run over several processes (``--distributed``), checked without JAX.

The command line checks them before it starts anything (``smcjax._cli._distributed``), and
:func:`smcjax.initialize_distributed` checks the same values with the same rules
(``smcjax._tuning.distributed``), so a bad value is one line naming it and the valid range
(docs/scaling.md, "Several hosts").

Where a setting is left out, JAX takes it from the cluster it detects (Slurm, Open MPI, ...);
every value given is checked here whatever the others are.
"""

import re
from typing import NamedTuple

from .errors import ConfigError
from .text import quoted

# A process that sends no heartbeat for this long counts as dead, and the processes wait
# this long for each other at the end of a run. JAX's own default (100 s) would let a run
# whose peer vanished without a word (a host switched off) hang for longer than a minute.
DEFAULT_HEARTBEAT_TIMEOUT_S = 30
# How long a process waits for every other one to join (JAX's default): jobs on a cluster
# do not start at the same second.
DEFAULT_INIT_TIMEOUT_S = 300
MAX_TIMEOUT_S = 86_400
# Far above any cluster smcjax runs on; a typo such as 10**9 is refused.
MAX_PROCESSES = 100_000
# In an output path of a distributed run, the process's index (docs/scaling.md).
PROCESS_FIELD = "{process}"

# A host name (RFC 1123 labels, underscores tolerated), an IPv4 address, or an IPv6 address
# in brackets, as gRPC takes them.
_HOST = re.compile(r"[A-Za-z0-9_](?:[A-Za-z0-9_.-]*[A-Za-z0-9_])?|\[[0-9A-Fa-f:.]+\]")


class DistributedSettings(NamedTuple):
    """Checked settings; ``None`` where JAX is to detect the value from the cluster."""

    coordinator: str | None = None
    num_processes: int | None = None
    process_id: int | None = None
    heartbeat_timeout: int = DEFAULT_HEARTBEAT_TIMEOUT_S
    init_timeout: int = DEFAULT_INIT_TIMEOUT_S


def _whole(value, name: str, low: int, high: int, what: str) -> int:
    """``value`` as an int in [low, high]: an int or a string of ASCII decimal digits."""
    if isinstance(value, str) and value.strip().isascii() and value.strip().isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"{name} must be {what}, got {quoted(value)}")
    return value


def parse_coordinator(value, name: str = "--coordinator") -> str:
    """``HOST:PORT`` (host name, IPv4 address or ``[IPv6]``; port 1 to 65535), normalised.

    Raises
    ------
    ConfigError
        Anything else, naming the form.
    """
    form = f"{name} must be HOST:PORT (a host name or address and a port from 1 to 65535)"
    if not isinstance(value, str):
        raise ConfigError(f"{form}, got {quoted(value)}")
    host, colon, port = value.strip().rpartition(":")
    if not colon or not _HOST.fullmatch(host) or not (port.isascii() and port.isdigit()):
        raise ConfigError(f"{form}, got {quoted(value)}")
    if not 1 <= int(port) <= 65535:
        raise ConfigError(f"{name} port must be from 1 to 65535, got {quoted(value)}")
    return f"{host}:{int(port)}"


def check_settings(
    coordinator=None,
    num_processes=None,
    process_id=None,
    heartbeat_timeout=None,
    init_timeout=None,
    *,
    names: dict | None = None,
) -> DistributedSettings:
    """The settings checked, defaults filled in; ``names`` maps each field to the name an
    error uses (the command line's flags, the API's arguments by default).

    Raises
    ------
    ConfigError
        A coordinator that is not HOST:PORT, a process count below 1 (or above
        :data:`MAX_PROCESSES`), a process index outside ``0 .. N - 1``, a timeout that is not
        a whole number of seconds from 1 to :data:`MAX_TIMEOUT_S`.
    """
    names = {field: field for field in DistributedSettings._fields} | (names or {})
    if coordinator is not None:
        coordinator = parse_coordinator(coordinator, names["coordinator"])
    if num_processes is not None:
        num_processes = _whole(
            num_processes,
            names["num_processes"],
            1,
            MAX_PROCESSES,
            f"a whole number from 1 to {MAX_PROCESSES:,}",
        )
    if process_id is not None:
        top = MAX_PROCESSES if num_processes is None else num_processes
        limit = (
            f"a whole number from 0 to {top - 1} ({names['num_processes']} {num_processes})"
            if num_processes is not None
            else "a whole number >= 0"
        )
        process_id = _whole(process_id, names["process_id"], 0, top - 1, limit)
    timeouts = {}
    for field, value, default in (
        ("heartbeat_timeout", heartbeat_timeout, DEFAULT_HEARTBEAT_TIMEOUT_S),
        ("init_timeout", init_timeout, DEFAULT_INIT_TIMEOUT_S),
    ):
        timeouts[field] = (
            default
            if value is None
            else _whole(
                value,
                names[field],
                1,
                MAX_TIMEOUT_S,
                f"a whole number of seconds from 1 to {MAX_TIMEOUT_S:,}",
            )
        )
    return DistributedSettings(coordinator, num_processes, process_id, **timeouts)


def process_path(path, index: int) -> str:
    """``path`` with :data:`PROCESS_FIELD` replaced by the process index ``index``."""
    return str(path).replace(PROCESS_FIELD, str(index))
