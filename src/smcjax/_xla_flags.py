"""Whole-loop compilation of the rollout scans on XLA:CPU (docs/scaling.md).

XLA:CPU's thunk runtime launches one kernel per fused operation, about 50 ns each. A
closed-loop RK4 step is dozens of small fusions, so a 1000-step rollout pays that overhead
tens of thousands of times: four times the arithmetic itself. XLA already compiles a *small*
while loop into one function (its ``SmallWhileLoopHoistingPass``), but "small" defaults to
1 KiB touched per iteration, and a swarm of 50 particles exceeds it. ``import smcjax`` raises
the threshold to :data:`SMALL_LOOP_BYTES` in ``XLA_FLAGS``, which JAX reads when it starts
its backend.

This module never imports JAX (``smcjax.bridge`` must stay NumPy-only).
``SMCJAX_XLA_LOOPS=0`` leaves XLA's default; a threshold already in ``XLA_FLAGS`` wins.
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


def compile_small_loops_whole() -> None:
    """Set the threshold in ``XLA_FLAGS``, or warn if JAX's backend has already started."""
    if os.environ.get("SMCJAX_XLA_LOOPS", "1") == "0":
        return
    flags = os.environ.get("XLA_FLAGS", "")
    if SMALL_LOOP_KEY in flags:
        return
    if _jax_backend_started():
        warnings.warn(
            "JAX had started before smcjax was imported, so rollout loops are compiled "
            "operation by operation (about 4x slower on CPU); import smcjax first, or set "
            f"XLA_FLAGS='{with_small_loop_threshold(flags)}' before starting Python",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = with_small_loop_threshold(flags)
