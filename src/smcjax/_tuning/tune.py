"""Offline gain tuning: the whole swarm's closed-loop rollouts in one vmapped call.

Each iteration evaluates every particle's gains with one ``jax.vmap``-ed fixed-step rollout
(``swarm_cost``), then updates the swarm. Iterations run in jitted chunks of
``checkpoint_every``: a ``lax.scan`` of ask / evaluate / tell compiled ahead of time, so the
Python loop around it only drives the progress line and the checkpoints, and compile time is
measured apart from run time. Iteration i uses the key ``fold_in(iteration_key, i)``, so a
chunked, interrupted or resumed run gives the same gains, bit for bit, as one uninterrupted run
on the same machine.

The chunk is one module-level jitted function of the optimiser, the cost (both pytrees,
``smcjax._tuning.cost``), the key and the state: a second ``tune`` in the process on a scenario of
the same structure, with another seed, bounds, iteration count or parameter values, reuses
its compiled program. Chunks are ``checkpoint_every`` long; a shorter remainder runs as
single iterations, so any iteration count needs at most two programs.
"""

import dataclasses
import functools
import hashlib
import io
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._jax_setup import compile_events
from .._sim.build import build_closed_loop
from .._spec.errors import ConfigError
from .._spec.files import atomic_write, read_input
from .._spec.schema import GAINS_SCHEMA as GAINS_SCHEMA
from .._spec.schema import gains_document
from .._version import __version__
from ..optim import MPSO, PSO, Bounds, state_from_dict, state_to_dict
from .cost import evaluate_cost, make_cost
from .resources import check_compiled
from .sharding import resolve_devices, shard_batch

ALGORITHMS = ("mpso", "pso")


@dataclasses.dataclass
class TuneResult:
    """What a tuning run found.

    Attributes
    ----------
    gains : dict
        All controller gains: the tuned ones and the fixed ones from the scenario.
    cost : float
        The objective of ``gains``, re-evaluated by a single rollout (what ``smcjax simulate
        --gains`` reports).
    history : list of float
        Best cost after each iteration.
    timing : dict
        ``compile_s`` (tracing, lowering and compiling, or loading from the persistent
        cache), ``compilations`` (programs XLA compiled), ``cache_hits`` (programs loaded
        from the persistent cache), ``run_s`` (without compilation), ``rollouts``,
        ``steps_per_rollout``, ``devices``.
    """

    scenario: object
    names: tuple
    gains: dict
    cost: float
    swarm_cost: float
    history: list
    algorithm: str
    seed: int
    particles: int
    subswarms: int
    iterations: int
    timing: dict

    def to_json(self) -> dict:
        """The GAINS.json document (schema ``smcjax.gains/1``)."""
        return gains_document(
            self.scenario,
            self.gains,
            smcjax_version=__version__,
            tuned=list(self.names),
            cost=self.cost,
            objective=self.scenario.tuning.objective,
            history=list(self.history),
            algorithm=self.algorithm,
            seed=self.seed,
            particles=self.particles,
            subswarms=self.subswarms,
            iterations=self.iterations,
            timing=dict(self.timing),
        )


def make_optimizer(algorithm, bounds, particles, subswarms, iterations, random_factors=True):
    if algorithm not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algorithm!r}; valid: {', '.join(ALGORITHMS)}")
    if particles < 1:
        raise ConfigError(f"particles must be at least 1, got {particles}")
    if subswarms < 1 or particles % subswarms:
        raise ConfigError(
            f"subswarms must divide particles: {particles} particles, {subswarms} subswarms"
        )
    if iterations < 1:
        raise ConfigError(f"iterations must be at least 1, got {iterations}")
    common = dict(
        num_particles=particles,
        num_subswarms=subswarms,
        num_iterations=iterations,
        bounds=bounds,
        boundary="reflect",
        velocity_limit=0.2,
    )
    if algorithm == "mpso":
        return MPSO(random_factors=random_factors, **common)
    return PSO(**common)


def search_bounds(scenario) -> tuple[tuple, Bounds]:
    tuning = scenario.tuning
    if not tuning.bounds:
        raise ConfigError(
            "the scenario has no [tuning] bounds; add e.g. bounds = { Kp = [1.0, 300.0] }"
        )
    names = tuning.names
    lower = jnp.array([tuning.bounds[n][0] for n in names])
    upper = jnp.array([tuning.bounds[n][1] for n in names])
    log_scale = jnp.array([n in tuning.log_scale for n in names])
    return names, Bounds(lower, upper, log_scale)


def _fingerprint(scenario, algorithm, particles, subswarms, iterations, seed, random_factors):
    text = json.dumps(
        [scenario.to_dict(), algorithm, particles, subswarms, iterations, seed, random_factors],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()


CHECKPOINT_SCHEMA = "smcjax.tune-checkpoint/1"


def _checkpoint_digest(arrays: dict) -> str:
    """SHA-256 of every array's name, dtype, shape and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        value = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{value.dtype.str}|{value.shape}|".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def _save_checkpoint(path: Path, state, history, fingerprint) -> None:
    """Atomic write (a crash during the write leaves the previous checkpoint intact), with a
    checksum of the content so that a damaged file is refused on resume, never resumed."""
    arrays = {
        "schema": np.asarray(CHECKPOINT_SCHEMA),
        "history": np.asarray(history, dtype=float),
        "fingerprint": np.asarray(fingerprint),
        **{f"state_{k}": v for k, v in state_to_dict(state).items()},
    }
    with atomic_write(path, "wb") as handle:
        np.savez(handle, checksum=np.asarray(_checkpoint_digest(arrays)), **arrays)


def _load_checkpoint(path: Path, fingerprint, template):
    """The swarm state and history saved by :func:`_save_checkpoint`, checked against the
    run's ``fingerprint`` and the shapes and dtypes of a fresh state ``template``.

    Any damage (empty, truncated, flipped bytes, another format, a pickle, missing fields,
    wrong shapes) or a checkpoint of another run raises :class:`ConfigError`; the file is
    never unpickled, and anything but a regular file (a FIFO would block the read) is refused
    before it is opened.
    """
    where = f"checkpoint {str(path)!r}"
    try:
        content = read_input(path, "checkpoint")
    except OSError as err:
        raise ConfigError(f"cannot read {where}: {err.strerror or err}") from None
    try:
        data = np.load(io.BytesIO(content), allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a plain .npy array
            raise ConfigError(f"{where} is not an smcjax tuning checkpoint (a plain array)")
        with data:
            arrays = {name: data[name] for name in data.files}
    except ConfigError:
        raise
    except Exception as err:  # zipfile, zlib, EOF, pickle refusal: all mean a damaged file
        raise ConfigError(
            f"{where} is damaged or not a checkpoint ({type(err).__name__}); delete it or "
            "run without --resume"
        ) from None
    checksum = arrays.pop("checksum", None)
    if checksum is None or "schema" not in arrays or str(arrays["schema"]) != CHECKPOINT_SCHEMA:
        raise ConfigError(
            f"{where} is not an smcjax tuning checkpoint (schema {CHECKPOINT_SCHEMA}); delete "
            "it or run without --resume"
        )
    if str(checksum) != _checkpoint_digest(arrays):
        raise ConfigError(
            f"{where} fails its checksum (a damaged file); delete it or run without --resume"
        )
    if "fingerprint" not in arrays or str(arrays["fingerprint"]) != fingerprint:
        raise ConfigError(
            f"{where} belongs to another tuning run (scenario, algorithm, swarm size, "
            "iterations or seed differ)"
        )
    expected = state_to_dict(template)
    saved = {k[6:]: v for k, v in arrays.items() if k.startswith("state_")}
    try:
        state = state_from_dict(saved)
    except ConfigError as err:  # names the missing or unknown fields
        raise ConfigError(f"{where}: {err}") from None
    for name, value in expected.items():
        if saved[name].shape != value.shape or saved[name].dtype != value.dtype:
            raise ConfigError(
                f"{where}: swarm field {name} has shape {saved[name].shape} "
                f"{saved[name].dtype}, this run needs {value.shape} {value.dtype}"
            )
    history = arrays.get("history")
    if history is None or history.ndim != 1 or history.size != int(state.iteration):
        raise ConfigError(
            f"{where}: the history does not match the saved iteration {int(state.iteration)}"
        )
    return state, [float(v) for v in history]


@functools.partial(jax.jit, static_argnames=("length", "devices"))
def _run_chunk(optimizer, cost, key, state, *, length, devices):
    """``length`` iterations from ``state`` (``optimizer.run``), the swarm over ``devices``."""
    batch_cost = shard_batch(jax.vmap(cost), devices, optimizer.num_particles, "particles")
    return optimizer.run(key, batch_cost, length, state)


def _rollouts_per_evaluation(cost_fn) -> int:
    return int(getattr(cost_fn, "rollouts", 1))


def compile_counts(timing: dict) -> str:
    """``"2 compiled, 1 from the cache"``: the CLI summary's account of the programs."""
    return f"{timing['compilations']} compiled, {timing['cache_hits']} from the cache"


class ProgressLine:
    """A dependency-free progress bar on stderr: iteration, best cost, rollouts per second."""

    def __init__(self, total: int, stream=None, width: int = 28):
        self.total, self.width = total, width
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()

    def __call__(self, iteration: int, best: float, rate: float) -> None:
        filled = int(self.width * iteration / self.total)
        bar = "#" * filled + "-" * (self.width - filled)
        text = f"[{bar}] iter {iteration}/{self.total}  best {best:.6g}  {rate:,.0f} rollouts/s"
        self.stream.write(("\r" + text) if self.tty else text + "\n")
        if self.tty and iteration == self.total:
            self.stream.write("\n")
        self.stream.flush()


def tune(
    scenario,
    *,
    algorithm: str = "mpso",
    particles: int = 50,
    subswarms: int = 5,
    iterations: int = 90,
    seed: int = 0,
    random_factors: bool = True,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    checkpoint_every: int = 10,
    progress: Callable[[int, float, float], None] | None = None,
    cost_fn=None,
    devices: int | str = "auto",
) -> TuneResult:
    """Tune the scenario's ``[tuning]`` gains with MPSO (2.33)-(2.35) or PSO (2.31)-(2.32).

    Parameters
    ----------
    scenario : Scenario
        With a ``[tuning]`` table: the bounds name the tuned gains, the others stay fixed.
    algorithm : {"mpso", "pso"}
    particles, subswarms, iterations : int
        Swarm size, number of subswarms (DMS-PSO regrouping, docs/optimisers.md), iterations.
    seed : int
        PRNG seed; the same seed gives the same gains bit for bit on the same machine.
    random_factors : bool
        MPSO only: keep the r1, r2 of (2.31) (True) or use the printed (2.33) without them.
    checkpoint : path, optional
        Saved every ``checkpoint_every`` iterations (atomically); with ``resume`` the run
        continues from it to the same result as an uninterrupted run.
    progress : callable, optional
        Called as ``progress(iteration, best_cost, rollouts_per_second)`` after each chunk.
    cost_fn : callable, optional
        ``f(vector) -> cost`` replacing the scenario's nominal cost (robust tuning passes an
        aggregate over a scenario grid here). A pytree cost (``make_cost``,
        ``smcjax.robust_cost``) compiles once per structure; a plain function is traced
        into a new program on every call.
    devices : int or "auto"
        Shard the swarm's rollouts over this many JAX devices (``particles`` must be a
        multiple of it); the result equals the single-device one (``smcjax._tuning.sharding``).
        ``"auto"`` (default) uses as many as pay off for the batch
        (:func:`smcjax._tuning.sharding.auto_devices`): one for a small swarm, and one for a
        cost of several rollouts per particle (a robust grid), whose sharded costs differ from the
        one-device ones in the last bits (docs/scaling.md).

    Raises
    ------
    KeyboardInterrupt
        After saving the last completed chunk to ``checkpoint`` (if given).
    """
    names, bounds = search_bounds(scenario)
    optimizer = make_optimizer(algorithm, bounds, particles, subswarms, iterations, random_factors)
    cost_fn = cost_fn or make_cost(scenario, names)
    if not isinstance(cost_fn, eqx.Module):
        cost_fn = jax.tree_util.Partial(cost_fn)
    steps = build_closed_loop(scenario)[3].num_steps
    rollouts = _rollouts_per_evaluation(cost_fn)
    # A grid of several rollouts per particle (a robust cost) stays on one device by default:
    # its sharded program computes the grid's costs to other last bits than the one-device
    # program, and a tune amplified that to gains 3.5e-3 (relative) apart
    # (benchmarks/results/sharding.md), while "auto" promises the one-device result. An
    # explicit device count still shards it (1.81x on 2 devices there).
    if devices == "auto" and rollouts > 1:
        devices = 1
    devices = resolve_devices(devices, particles, rollouts * steps, "particles")
    key_init, _ = jax.random.split(jax.random.PRNGKey(seed))
    # ``optimizer.run`` splits its key into (init, iteration) keys; passing the seed's key
    # makes every chunk use the iteration keys of one long run.
    run_key = jax.random.PRNGKey(seed)

    fingerprint = _fingerprint(
        scenario, algorithm, particles, subswarms, iterations, seed, random_factors
    )
    checkpoint = Path(checkpoint) if checkpoint else None
    if resume:
        if checkpoint is None:
            raise ConfigError("--resume needs --checkpoint FILE")
        if not checkpoint.exists():
            raise ConfigError(f"no checkpoint to resume at {str(checkpoint)!r}")
        state, history = _load_checkpoint(checkpoint, fingerprint, optimizer.init(key_init))
    else:
        state, history = optimizer.init(key_init), []

    compiled = {}
    run_s = 0.0
    done = int(state.iteration)
    with compile_events() as events:
        while done < iterations:
            length = min(checkpoint_every, iterations - done)
            # A remainder runs as single iterations: no program per remainder length.
            pieces = [length] if length == checkpoint_every else [1] * length
            start = time.perf_counter()
            for piece in pieces:
                if piece not in compiled:
                    begin = time.perf_counter()
                    compiled[piece] = _run_chunk.lower(
                        optimizer, cost_fn, run_key, state, length=piece, devices=devices
                    ).compile()
                    check_compiled(
                        compiled[piece], "tuning", "use fewer --particles or [robust] variants"
                    )
                    start += time.perf_counter() - begin
                state, chunk_history = compiled[piece](optimizer, cost_fn, run_key, state)
                history.extend(float(v) for v in np.asarray(chunk_history))
            elapsed = time.perf_counter() - start
            run_s += elapsed
            done += length
            if checkpoint is not None:
                _save_checkpoint(checkpoint, state, history, fingerprint)
            if progress is not None:
                progress(done, history[-1], length * particles / max(elapsed, 1e-12))
        best = np.asarray(state.best_position)
        cost = float(evaluate_cost(cost_fn, jnp.asarray(best)))
    gains = dict(scenario.controller.gains)
    gains.update({name: float(best[i]) for i, name in enumerate(names)})
    return TuneResult(
        scenario=scenario,
        names=names,
        gains=gains,
        cost=cost,
        swarm_cost=float(state.best_fitness),
        history=history,
        algorithm=algorithm,
        seed=seed,
        particles=particles,
        subswarms=subswarms,
        iterations=iterations,
        timing={
            **events.summary(),
            "run_s": run_s,
            "rollouts": particles * iterations,
            "steps_per_rollout": steps,
            "devices": devices,
        },
    )
