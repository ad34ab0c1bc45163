"""Runs over several processes: JAX's multi-controller runtime (``jax.distributed``).

Every process runs the same program with the same seed (docs/scaling.md, "Several hosts").
:func:`initialize_distributed` joins them: from the settings given, or, where they are left
out, from the cluster JAX detects (Slurm, Open MPI, ...). After it, ``jax.devices()`` lists
every process's devices and the batch of a tune or a robust refinement is sharded over all
of them (``smcjax._tuning.sharding``); the optimiser's update is one replicated program, so
every process ends with the same gains.

CPU collectives
    On CPU, the processes exchange the sharded costs with Gloo over TCP, which ships inside
    jaxlib (no MPI or other install); a choice of your own
    (``JAX_CPU_COLLECTIVES_IMPLEMENTATION``) is kept.
Who writes
    Process 0 writes a run's outputs; the others write nothing, except where a path holds
    ``{process}`` (:data:`smcjax._spec.distributed.PROCESS_FIELD`), which every process
    replaces with its own index and writes (:func:`output_path`).
Agreement
    Processes that ran different commands would compute different swarms and deadlock or
    mix their results, so a tune first checks that every process has the same run
    (:func:`agree`) and stops with one line on every process otherwise.
A process that dies
    A process that stops sending heartbeats for ``heartbeat_timeout`` seconds counts as
    dead, and a collective whose peer closed its connection fails at once; JAX's runtime
    then either raises (:func:`lost_peer` recognises it) or ends the process itself
    (``abort``, with its log). ``smcjax`` commands run in a supervised child process that
    turns both into one line and exit status 3 (``smcjax._cli._distributed``).
"""

import hashlib
import json
import os
import re
from typing import NamedTuple

import jax
import numpy as np
from jax.experimental import multihost_utils

from .._spec.distributed import (
    PROCESS_FIELD,
    DistributedSettings,
    check_settings,
    process_path,
)
from .._spec.errors import ConfigError

# The names of the settings in the errors of the Python function.
API_NAMES = {
    "coordinator": "coordinator",
    "num_processes": "num_processes",
    "process_id": "process_id",
    "heartbeat_timeout": "heartbeat_timeout",
    "init_timeout": "init_timeout",
}


class Cluster(NamedTuple):
    """The processes of a run, as this process sees them.

    Attributes
    ----------
    process_index, process_count : int
        This process's index (0 writes the outputs) and how many processes there are.
    local_devices, devices : int
        This process's devices and every process's together.
    coordinator : str or None
        ``HOST:PORT`` of process 0's coordination service; None in a single process.
    """

    process_index: int
    process_count: int
    local_devices: int
    devices: int
    coordinator: str | None


def cluster() -> Cluster:
    """This run's processes (one, with no coordinator, before or without
    :func:`initialize_distributed`)."""
    from jax._src import distributed as jax_distributed

    return Cluster(
        process_index=jax.process_index(),
        process_count=jax.process_count(),
        local_devices=jax.local_device_count(),
        devices=jax.device_count(),
        coordinator=jax_distributed.global_state.coordinator_address,
    )


def _backend_started() -> bool:
    try:  # the private function _xla_flags uses too; without it, let JAX raise
        from jax._src.xla_bridge import backends_are_initialized
    except ImportError:
        return False
    return bool(backends_are_initialized())


def start(settings: DistributedSettings, names: dict) -> Cluster:
    """Join the processes with checked ``settings`` (``names``: what errors call them)."""
    if jax.distributed.is_initialized():
        return cluster()
    if _backend_started():
        raise ConfigError(
            "a distributed run must be initialised before JAX computes anything; call "
            "smcjax.initialize_distributed first thing after import smcjax"
        )
    if "JAX_CPU_COLLECTIVES_IMPLEMENTATION" not in os.environ:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(
            settings.coordinator,
            settings.num_processes,
            settings.process_id,
            initialization_timeout=settings.init_timeout,
            heartbeat_timeout_seconds=settings.heartbeat_timeout,
            # The processes wait this long for each other at the end (JAX's shutdown
            # barrier): a peer that died at the very end cannot hold the others longer.
            shutdown_timeout_seconds=settings.heartbeat_timeout,
        )
    except ValueError as err:  # JAX found no cluster to take the settings left out from
        missing = [
            names[field]
            for field in ("coordinator", "num_processes", "process_id")
            if getattr(settings, field) is None
        ]
        raise ConfigError(
            f"found no cluster (Slurm, Open MPI, ...) to take {', '.join(missing)} from "
            f"({err}); give {names['coordinator']} HOST:PORT, {names['num_processes']} N "
            f"and {names['process_id']} I"
        ) from None
    except RuntimeError as err:  # JaxRuntimeError: process 0 could not start its service
        raise ConfigError(
            f"{names['coordinator']} {settings.coordinator or '(detected)'}: cannot start the "
            f"coordination service there ({' '.join(str(err).split())}); the port may be in "
            "use, or the host not this machine's"
        ) from None
    return cluster()


def initialize_distributed(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    heartbeat_timeout: int | None = None,
    init_timeout: int | None = None,
) -> Cluster:
    """Join the processes of a run over several hosts (``smcjax ... --distributed``).

    Call it in every process, first thing after ``import smcjax`` (before JAX computes
    anything); :func:`smcjax.tune`, :func:`smcjax.refine` and :func:`smcjax.robust_cost`
    then shard their batch over every process's devices. Settings left out are taken from
    the cluster JAX detects (Slurm, Open MPI, ...). A second call returns the processes
    already joined.

    Parameters
    ----------
    coordinator : str, optional
        ``HOST:PORT`` where process 0 runs the coordination service (a port from 1 to
        65535 free on that host; the same for every process).
    num_processes : int, optional
        How many processes (>= 1).
    process_id : int, optional
        This process's index, 0 to ``num_processes - 1``.
    heartbeat_timeout : int, optional
        Seconds without a heartbeat after which a process counts as dead (default 30), and
        how long the processes wait for each other at the end.
    init_timeout : int, optional
        Seconds every process waits for the others to join (default 300).

    Returns
    -------
    Cluster

    Raises
    ------
    ConfigError
        A bad setting (one line naming it), no cluster to detect the settings left out from,
        JAX already started, or a coordinator that cannot be started.
    """
    settings = check_settings(
        coordinator, num_processes, process_id, heartbeat_timeout, init_timeout, names=API_NAMES
    )
    return start(settings, API_NAMES)


def output_path(path):
    """Where this process writes ``path``: the path itself in a single process; in a
    distributed run the path with ``{process}`` replaced by this process's index, or None
    (nothing to write) on the processes other than 0 when it holds no ``{process}``."""
    if path is None or not jax.distributed.is_initialized():
        return path
    index = jax.process_index()
    if PROCESS_FIELD in str(path):
        return process_path(path, index)
    return path if index == 0 else None


def input_path(path):
    """Where this process reads ``path`` (a checkpoint to resume): ``{process}`` replaced by
    its index in a distributed run; the same path for every process otherwise."""
    if path is None or not jax.distributed.is_initialized():
        return path
    return process_path(path, jax.process_index())


def agree(value, what: str) -> None:
    """Check that every process has the same ``value`` (JSON-able): one collective.

    Raises
    ------
    ConfigError
        On every process, naming the processes whose value differs from process 0's.
    """
    if jax.process_count() == 1:
        return
    text = json.dumps(value, sort_keys=True, default=str)
    digest = np.frombuffer(hashlib.sha256(text.encode()).digest(), dtype=np.uint8)
    every = np.asarray(multihost_utils.process_allgather(digest))
    differ = [index for index, row in enumerate(every) if not np.array_equal(row, every[0])]
    if differ:
        raise ConfigError(
            f"the processes disagree on {what}: process {', '.join(map(str, differ))} "
            "differs from process 0; start every process with the same command and files"
        )


def refused_processes(ok: bool) -> list[int]:
    """The indices of the processes whose ``ok`` is False: one collective every process
    takes part in, so that a refusal on one process stops all of them at the same point."""
    if jax.process_count() == 1:
        return [] if ok else [0]
    flags = multihost_utils.process_allgather(np.asarray([int(ok)], dtype=np.int32))
    return [index for index, flag in enumerate(np.asarray(flags).ravel()) if not flag]


def gather(tree):
    """Every leaf's whole value as a NumPy array on every process (a collective for the
    leaves sharded over other processes' devices); the leaves themselves in one process."""

    def whole(leaf):
        if isinstance(leaf, jax.Array) and not leaf.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(leaf, tiled=True))
        return np.asarray(leaf)

    return jax.tree.map(whole, tree)


# How XLA's runtime errors begin: an absl status code (``UNKNOWN: Gloo all-reduce failed``).
_RUNTIME_STATUS = re.compile(r"[A-Z][A-Z_]+: ")
# What the runtime's errors say when a collective or the coordination service lost a peer.
_PEER_SIGNS = re.compile(
    r"gloo|mpi|coordination|heartbeat|barrier|connection|socket|peer|unavailable|"
    r"deadline_exceeded",
    re.IGNORECASE,
)


def runtime_error(err: BaseException) -> bool:
    """Whether ``err`` is JAX's runtime failing in a distributed run (any runtime error
    there ends the run: the other processes cannot go on without this one).

    The runtime's error reaches Python as a ``JaxRuntimeError``, or, when it surfaces while
    an array is converted to a Python number, as a ``ValueError`` with the same status text.
    """
    if not jax.distributed.is_initialized() or isinstance(err, ConfigError):
        return False
    if isinstance(err, jax.errors.JaxRuntimeError):
        return True
    return isinstance(err, ValueError) and bool(_RUNTIME_STATUS.match(str(err)))


def lost_peer(err: BaseException) -> bool:
    """Whether ``err`` is JAX's runtime failing on a lost process (a collective whose peer
    is gone, the coordination service unreachable) in a distributed run."""
    return runtime_error(err) and bool(_PEER_SIGNS.search(str(err)))
