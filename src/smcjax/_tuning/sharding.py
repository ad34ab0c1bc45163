"""Sharding a batch of rollouts over several JAX devices.

The tuner's batch is the swarm (particles, each possibly a whole robust grid of scenarios);
the refiner's is the robust grid of one gain vector. Both are embarrassingly parallel along
their leading axis, so :func:`shard_batch` wraps the batched function in
:func:`jax.shard_map` over a one-dimensional :class:`jax.sharding.Mesh`: every device runs the
same vmapped rollout on its contiguous block of the batch, the other arguments are
replicated, and the results come back as one array sharded along that axis. Nothing is
padded: the batch size must be a multiple of the device count (a one-line
:class:`~smcjax.ConfigError` otherwise).

Each device computes exactly what a single device computes for the same elements, so the
sharded result equals the single-device one (``tests/sharding`` checks it bit for bit on
forced host devices, the robust grids too). That needs one compiler setting: a program over
several devices is compiled with :data:`SHARDED_COMPILER_OPTIONS` (:func:`compiler_options`),
see there. ``docs/scaling.md`` describes multi-host runs and GPUs.

``devices="auto"`` (:func:`auto_devices`) picks how many: ``import smcjax`` shows one CPU
device per core (``smcjax._xla_flags``), and a batch is spread over as many of them as keep
at least :data:`MIN_ROLLOUTS_PER_DEVICE` rollouts or :data:`MIN_STEPS_PER_DEVICE` rollout
steps per device and call, so that the per-call cost of several devices (starting their
threads, gathering the costs, about a millisecond per tuner iteration on CPU) stays small
against the work; a small swarm stays on one device.

Several processes
    After :func:`smcjax.initialize_distributed`, ``jax.devices()`` lists every process's
    devices, and a mesh must hold some of each: a process none of whose devices is in it
    could not read the result. So with more than one process the mesh takes the same number
    of devices from every process, process by process (each process owns a contiguous block
    of the batch), and ``"auto"`` means every device that divides the batch evenly
    (:func:`spanning_devices`), whatever the work: the processes were started to share it.
    ``devices=1`` is no sharding at all: every process evaluates the whole batch itself (what
    a robust report's single evaluation does).
"""

from collections.abc import Callable, Sequence

import jax
from jax.sharding import Mesh, PartitionSpec

from .._spec.errors import ConfigError

BATCH_AXIS = "batch"
# Rollout steps per device and call below which one more device does not reliably pay off:
# about 20 ms of rollouts on one CPU core: below it the measured gain varied from run to run
# (benchmarks/results/sharding.md), so a batch shards from 1 M steps per device on.
MIN_STEPS_PER_DEVICE = 1_000_000
# Rollouts per device and call from which a batch shards whatever their length: a swarm of
# 256 particles on 2 devices, a robust tune of 64 particles x 16 scenarios (512 rollouts a
# device), which ran 1.3-1.9x faster on 2 idle cores (benchmarks/results/sharding.md).
MIN_ROLLOUTS_PER_DEVICE = 128

# XLA's options for a program over several devices. Its SPMD partitioner ends with a cleanup
# pipeline that runs common-subexpression elimination *before* the algebraic simplifier has
# seen the module, while the one-device pipeline runs it only after simplification (XLA's
# pass dumps of both). The simplifier then met another graph and rewrote other divisions into
# products with a reciprocal (7 vector divides in the Van der Pol grid's loop against 4), so
# the partitioned program rounded some costs differently (docs/scaling.md, "Same result").
# Without CSE the program on each device goes through the simplifier as the one-device
# program does, and the grids measured (Van der Pol's, the tank's) gave the one-device
# costs, gains and histories bit for bit (tests/sharding).
SHARDED_COMPILER_OPTIONS = {"xla_disable_hlo_passes": "cse"}


def parse_devices(value) -> int | str:
    """``"auto"`` or a whole number >= 1, from a CLI string or a Python value.

    Raises
    ------
    ConfigError
        Anything else, naming the valid choices.
    """
    if value == "auto":
        return value
    if isinstance(value, str) and value.strip().isdecimal():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"devices must be 'auto' or a positive whole number, got {value!r}")
    return value


def compiler_options(devices: int) -> dict | None:
    """XLA's compiler options for a program over ``devices`` devices: None for one (the
    one-device program as it always was), :data:`SHARDED_COMPILER_OPTIONS` for several."""
    return dict(SHARDED_COMPILER_OPTIONS) if devices > 1 else None


def auto_devices(size: int, steps_per_element: int, rollouts_per_element: int = 1) -> int:
    """How many devices pay off for a batch of ``size`` elements of ``steps_per_element``
    rollout steps (``rollouts_per_element`` rollouts: a robust grid's size).

    The largest count up to ``jax.device_count()`` that divides ``size`` and leaves every
    device at least :data:`MIN_ROLLOUTS_PER_DEVICE` rollouts or
    :data:`MIN_STEPS_PER_DEVICE` rollout steps per call; 1 if none does.
    """
    work = size * steps_per_element
    rollouts = size * rollouts_per_element
    for count in range(jax.device_count(), 1, -1):
        if size % count == 0 and (
            work >= count * MIN_STEPS_PER_DEVICE or rollouts >= count * MIN_ROLLOUTS_PER_DEVICE
        ):
            return count
    return 1


def spanning_devices(size: int, what: str = "batch") -> int:
    """``"auto"`` over several processes: k devices of every process, k the largest count up
    to the fewest local devices of a process for which the batch divides over k x processes.

    Raises
    ------
    ConfigError
        If the batch does not even divide over the processes.
    """
    processes = jax.process_count()
    local = min(len(group) for group in _devices_by_process())
    for per_process in range(local, 0, -1):
        if size % (per_process * processes) == 0:
            return per_process * processes
    raise ConfigError(
        f"{size} {what} do not divide over the {processes} processes; use a multiple of "
        f"{processes}"
    )


def _devices_by_process() -> list[list]:
    """Every process's devices, in process order, each process's in JAX's order."""
    groups: dict[int, list] = {}
    for device in jax.devices():
        groups.setdefault(device.process_index, []).append(device)
    return [groups[index] for index in sorted(groups)]


def resolve_devices(
    devices, size: int, steps_per_element: int, what: str = "batch", rollouts_per_element: int = 1
) -> int:
    """The device count for ``devices`` (``"auto"`` or a number), checked against the batch.

    With several processes, ``"auto"`` is :func:`spanning_devices` and a number must be a
    multiple of the process count (or 1: every process evaluates the whole batch itself).

    Raises
    ------
    ConfigError
        A bad value, more devices than JAX sees, or a batch that does not divide over them.
    """
    devices = parse_devices(devices)
    if devices == "auto" and jax.process_count() > 1:
        return spanning_devices(size, what)
    if devices == "auto":
        return auto_devices(size, steps_per_element, rollouts_per_element)
    device_mesh(devices)
    if size % devices:
        raise ConfigError(
            f"{size} {what} do not divide over {devices} devices; use a multiple of {devices}"
        )
    return devices


def device_mesh(devices: int) -> Mesh:
    """A one-dimensional mesh named ``"batch"`` over the first ``devices`` JAX devices; with
    several processes, over the first ``devices / processes`` devices of each.

    Raises
    ------
    ConfigError
        If ``devices`` is below 1 or above ``jax.device_count()``, or with several processes
        neither 1 nor a multiple of their count.
    """
    available = jax.devices()
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise ConfigError(f"devices must be 'auto' or a positive whole number, got {devices!r}")
    processes = jax.process_count()
    if processes > 1:
        return _spanning_mesh(devices, processes)
    if devices > len(available):
        hint = (
            "; on CPU set SMCJAX_HOST_DEVICES=N (or "
            "XLA_FLAGS=--xla_force_host_platform_device_count=N) before JAX starts"
            if available[0].platform == "cpu"
            else ""
        )
        raise ConfigError(
            f"--devices {devices} asks for more devices than the {len(available)} "
            f"{available[0].platform} device{'s' if len(available) > 1 else ''} JAX sees{hint}"
        )
    return Mesh(available[:devices], (BATCH_AXIS,))


def _spanning_mesh(devices: int, processes: int) -> Mesh:
    if devices == 1:  # no sharding: every process evaluates the whole batch on its own device
        return Mesh(jax.local_devices()[:1], (BATCH_AXIS,))
    groups = _devices_by_process()
    local = min(len(group) for group in groups)
    if devices % processes or devices // processes > local:
        raise ConfigError(
            f"--devices {devices} over {processes} processes must be a multiple of "
            f"{processes} and at most {local * processes} (the same number of devices from "
            f"every process, at most the {local} of each)"
        )
    per_process = devices // processes
    return Mesh([device for group in groups for device in group[:per_process]], (BATCH_AXIS,))


def shard_batch(
    fn: Callable,
    devices: int,
    size: int,
    what: str = "batch",
    batched_argnums: Sequence[int] = (0,),
) -> Callable:
    """Run ``fn`` with the leading axis of its batched arguments split over ``devices``.

    Parameters
    ----------
    fn : callable
        A batched function: every leaf of the arguments in ``batched_argnums`` has a leading
        axis of length ``size``, every output leaf has one too (e.g. ``jax.vmap(cost)``).
    devices : int
        Number of devices; 1 returns ``fn`` itself.
    size : int
        The batch size, checked to be a multiple of ``devices``.
    what : str
        What the batch is, for the error message (``"particles"``, ``"robust scenarios"``).
    batched_argnums : sequence of int
        Positions of the sharded arguments; the others are replicated on every device.

    Returns
    -------
    callable
        Same signature and results as ``fn``; traceable (jit, vmap, grad).
    """
    mesh = device_mesh(devices)
    if devices == 1:
        return fn
    if size % devices:
        raise ConfigError(
            f"{size} {what} do not divide over {devices} devices; use a multiple of {devices}"
        )

    def sharded(*args):
        specs = tuple(
            PartitionSpec(BATCH_AXIS) if i in batched_argnums else PartitionSpec()
            for i in range(len(args))
        )
        # check_vma=False: the rollout's scan starts from constant (unvarying) carries.
        return jax.shard_map(
            fn,
            mesh=mesh,
            in_specs=specs,
            out_specs=PartitionSpec(BATCH_AXIS),
            check_vma=False,
        )(*args)

    return sharded
