"""What the networked backends share: ``SCHEME://HOST:PORT`` URLs, host names, timeouts.

Modbus TCP (:mod:`.modbus`) and OPC UA (:mod:`.opcua`) name a process the same way, and
refuse a bad address with the same one-line messages: the rules live here once.
"""

from __future__ import annotations

import ipaddress
import math
import re

from ..._spec.errors import ConfigError
from ..._spec.text import quoted
from .base import IO_URLS

#: The clients' connect and response timeout [wall s] (``--timeout``).
DEFAULT_TIMEOUT_S = 0.5

#: One label of a host name (RFC 1123): 1 to 63 ASCII letters, digits and hyphens, neither
#: first nor last a hyphen.
_HOST_LABEL = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?")


def check_timeout(timeout: float, what: str = "--timeout") -> float:
    """``timeout`` [wall s] if it is a finite number > 0, else a ConfigError naming ``what``."""
    if not (timeout > 0.0 and math.isfinite(timeout)):
        raise ConfigError(f"{what} must be a finite number > 0 s, got {timeout}")
    return float(timeout)


def check_host(host: str, what: str) -> str:
    """``host`` if it is an IPv4 or IPv6 address or a valid host name, else a ConfigError.

    ``what`` names the option in the one-line message (e.g. ``--io 'modbus://...'``).
    """
    valid = "valid: a host name (labels of 1-63 letters, digits, '-'), an IPv4 or an IPv6 address"
    if not host:
        raise ConfigError(f"{what}: no host; {valid}")
    if ":" in host:
        try:
            return str(ipaddress.IPv6Address(host))
        except ValueError:
            raise ConfigError(f"{what}: {quoted(host)} is not an IPv6 address") from None
    if host.replace(".", "").isdecimal():
        try:
            return str(ipaddress.IPv4Address(host))
        except ValueError:
            raise ConfigError(f"{what}: {quoted(host)} is not an IPv4 address") from None
    if len(host) > 253:
        raise ConfigError(f"{what}: the host name has {len(host)} characters (at most 253)")
    for label in host.split("."):
        if len(label) > 63:
            raise ConfigError(
                f"{what}: the host label {quoted(label)} has {len(label)} characters; {valid}"
            )
        if not _HOST_LABEL.fullmatch(label):
            raise ConfigError(f"{what}: {quoted(label)} is not a host-name label; {valid}")
    return host


def parse_host_port_url(url: str, scheme: str) -> tuple[str, int]:
    """``SCHEME://HOST:PORT`` (a trailing ``/`` allowed) -> (host, port).

    HOST is a name, an IPv4 or a bracketed IPv6 address, PORT 1 to 65535 in ASCII digits.
    Anything else is a :class:`ConfigError` with one line that names the problem (the URL
    quoted, cut to a bounded length).
    """
    what = f"--io {quoted(url)}"
    usage = f"{what} is not valid; valid: {IO_URLS}"
    prefix = f"{scheme}://"
    if not url.startswith(prefix):
        raise ConfigError(usage)
    rest = url[len(prefix) :]
    if rest.endswith("/"):
        rest = rest[:-1]
    if rest.startswith("["):
        host, sep, port_text = rest[1:].partition("]:")
        if not sep or not host:
            raise ConfigError(usage)
        host = check_host(host, what)
        if ":" not in host:
            raise ConfigError(f"{what}: {quoted(host)} in brackets is not an IPv6 address")
    else:
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            raise ConfigError(usage)
        host = check_host(host, what)
    # str.isdigit() accepts '²' and other digits int() refuses: ASCII digits only.
    if not (port_text.isascii() and port_text.isdigit()) or len(port_text) > 5:
        raise ConfigError(f"{what}: the port {quoted(port_text)} is not a number 1..65535")
    port = int(port_text)
    if not 0 < port < 65536:
        raise ConfigError(f"{what}: port must be 1..65535, got {port}")
    return host, port


def shown_host(host: str) -> str:
    """``host`` as a URL writes it: an IPv6 address in brackets."""
    return f"[{host}]" if ":" in host else host
