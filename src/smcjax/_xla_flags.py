"""XLA:CPU settings made before JAX starts: whole-loop compilation, one device per core.

Both are read by XLA once, from ``XLA_FLAGS``, when JAX starts its backend (docs/scaling.md).

XLA:CPU's thunk runtime launches one kernel per fused operation, about 50 ns each. A
closed-loop RK4 step is dozens of small fusions, so a 1000-step rollout pays that overhead
tens of thousands of times: four times the arithmetic itself. XLA already compiles a *small*
while loop into one function (its ``SmallWhileLoopHoistingPass``), but "small" defaults to
1 KiB touched per iteration, and a swarm of 50 particles exceeds it. ``import smcjax`` raises
the threshold to :data:`SMALL_LOOP_BYTES` in ``XLA_FLAGS``, which JAX reads when it starts
its backend.

XLA:CPU also shows a single CPU device unless told otherwise, and a loop compiled whole runs
on one thread, so a swarm would use one core of the machine. ``import smcjax`` therefore asks
for one host device per core the process may run on (``os.sched_getaffinity``), which
``devices="auto"`` (``smcjax._tuning.sharding.auto_devices``) spreads a large batch over; a small
batch stays on one device, so the extra devices cost it nothing.

This module never imports JAX (``smcjax.bridge`` must stay NumPy-only).
``SMCJAX_XLA_LOOPS=0`` leaves XLA's default loop threshold; ``SMCJAX_HOST_DEVICES=N`` asks for
N host devices instead of one per core (``1``: JAX's default single device). A threshold or a
device count already in ``XLA_FLAGS`` wins.
"""

import os
import re
import sys
import warnings

SMALL_LOOP_KEY = "xla_cpu_small_while_loop_byte_threshold"
# Bytes one loop iteration may touch and still be compiled as one function: 10,000 particles
# of the Van der Pol swarm touch about 12 MB. Loops over larger arrays keep XLA's
# per-operation kernels, which can spread over several cores.
SMALL_LOOP_BYTES = 64 * 2**20
HOST_DEVICES_KEY = "xla_force_host_platform_device_count"


def with_small_loop_threshold(flags: str, nbytes: int = SMALL_LOOP_BYTES) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) with the small-loop threshold set to ``nbytes``,
    unless it sets one already; merged into an existing ``--xla_backend_extra_options``."""
    if SMALL_LOOP_KEY in flags:
        return flags
    option = f"{SMALL_LOOP_KEY}={nbytes}"
    match = re.search(r"--xla_backend_extra_options=(\S*)", flags)
    if match is None:
        return f"{flags} --xla_backend_extra_options={option}".strip()
    merged = f"{match.group(1)},{option}" if match.group(1) else option
    return f"{flags[: match.start(1)]}{merged}{flags[match.end(1) :]}"


def _jax_backend_started() -> bool:
    if "jax" not in sys.modules:
        return False
    try:  # a private JAX function: without it, assume not started (the flag is then set)
        from jax._src.xla_bridge import backends_are_initialized
    except ImportError:
        return False
    return bool(backends_are_initialized())


def usable_cores() -> int:
    """The number of CPU cores this process may run on (its affinity mask, else all)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def host_device_count() -> int:
    """Host devices to ask XLA for: ``SMCJAX_HOST_DEVICES`` if set, else one per core.

    An unusable value warns (an import must not fail over it) and gives one device.
    """
    value = os.environ.get("SMCJAX_HOST_DEVICES", "auto").strip()
    if value in ("", "auto"):
        return usable_cores()
    if not value.isdigit() or int(value) < 1:
        warnings.warn(
            f"SMCJAX_HOST_DEVICES must be a whole number >= 1 or 'auto', got {value!r}; "
            "using one host device",
            RuntimeWarning,
            stacklevel=4,
        )
        return 1
    return int(value)


def with_host_devices(flags: str, count: int) -> str:
    """``flags`` with ``count`` forced host devices, unless it sets a count already."""
    if HOST_DEVICES_KEY in flags or count <= 1:
        return flags
    return f"{flags} --{HOST_DEVICES_KEY}={count}".strip()


def smcjax_flags(flags: str) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) with what smcjax sets added (settings there win)."""
    if os.environ.get("SMCJAX_XLA_LOOPS", "1") != "0":
        flags = with_small_loop_threshold(flags)
    return with_host_devices(flags, host_device_count())


def set_xla_flags() -> None:
    """Add smcjax's settings to ``XLA_FLAGS``, or warn if JAX's backend has already started."""
    flags = os.environ.get("XLA_FLAGS", "")
    wanted = smcjax_flags(flags)
    if wanted == flags:
        return
    if _jax_backend_started():
        warnings.warn(
            "JAX had started before smcjax was imported, so its XLA settings are not in "
            "effect (rollout loops compiled operation by operation, about 4x slower on CPU; "
            f"one CPU device); import smcjax first, or set XLA_FLAGS='{wanted}' before "
            "starting Python",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = wanted
