"""Up-front memory checks: refuse, with the estimate and an alternative, what cannot fit.

A compiled program's memory is known before it runs: XLA's buffer assignment gives its
temporaries, arguments and outputs (``Compiled.memory_analysis()``). :func:`check_compiled`
compares that with the memory the device has free and raises :class:`ConfigError` instead
of letting the run die later with ``RESOURCE_EXHAUSTED`` or the kernel's OOM killer.
Measurements behind the estimates: ``benchmarks/results/memory.md``.
"""

import os

from .._spec.errors import ConfigError

GIB = 2.0**30


def available_memory(device=None) -> int | None:
    """Bytes the program may use: the accelerator's limit less what is in use, or the host's
    available memory (``MemAvailable`` of /proc/meminfo, else physical memory) on CPU; None
    where neither is known."""
    if device is not None and device.platform != "cpu":
        stats = device.memory_stats() or {}
        if "bytes_limit" in stats:
            return int(stats["bytes_limit"] - stats.get("bytes_in_use", 0))
    host = None
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    host = int(line.split()[1]) * 1024
    except OSError:
        pass
    if host is None:
        try:
            host = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None
    # A container's memory limit (cgroup v2) can be far below what the host reports.
    try:
        with open("/sys/fs/cgroup/memory.max") as handle:
            limit = handle.read().strip()
        with open("/sys/fs/cgroup/memory.current") as handle:
            current = int(handle.read().strip())
        if limit != "max":
            host = min(host, int(limit) - current)
    except (OSError, ValueError):
        pass
    return host


def compiled_bytes(compiled) -> int | None:
    """XLA's estimate of a compiled program's peak memory (temporaries, arguments, outputs),
    None where the backend gives none."""
    try:
        stats = compiled.memory_analysis()
    except Exception:  # backends without the analysis raise NotImplementedError or XlaError
        return None
    if stats is None:
        return None
    return int(
        stats.temp_size_in_bytes
        + stats.argument_size_in_bytes
        + stats.output_size_in_bytes
        - stats.alias_size_in_bytes
    )


def check_fits(needed: int | None, what: str, advice: str, device=None) -> None:
    """Raise :class:`ConfigError` if ``needed`` bytes exceed the available memory."""
    available = available_memory(device)
    if needed is None or available is None or needed <= available:
        return
    raise ConfigError(
        f"{what} needs about {needed / GIB:.3g} GiB, more than the {available / GIB:.3g} GiB "
        f"available; {advice}"
    )


def check_compiled(compiled, what: str, advice: str) -> None:
    """Refuse a compiled program whose memory estimate exceeds the available memory of the
    default device (the one smcjax's programs run on, or the first of a sharded run)."""
    import jax

    check_fits(compiled_bytes(compiled), what, advice, jax.devices()[0])
