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

One loop
    :func:`swarm_search` is the tuning loop of every swarm search in smcjax: the seed's keys
    (the swarm from the first half of ``PRNGKey(seed)``, iteration i moved with
    ``fold_in`` of its second half and i), the chunks, the best-cost history and the
    progress and checkpoint hook. How a chunk's iterations are evaluated is its stepper's:
    :class:`CompiledChunks` (``tune``'s, the costs inside the compiled scan) or
    :class:`HostSteps` (one iteration per call, the swarm's costs from a function the
    caller runs, as ``smcjax reproduce`` does to evaluate them with the batched program
    that also runs its tables).
"""

import dataclasses
import functools
import hashlib
import io
import json
import math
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
from .cost import constrained_result, make_cost
from .distributed import agree, gather, input_path, output_path
from .programs import cached_program, evaluate
from .resources import check_compiled
from .sharding import compiler_options, resolve_devices, shard_batch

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
        Best cost after each iteration; with ``[tuning] constraints`` the swarm's rank key
        (the cost while feasible, ``1e150 (1 + violation)`` before,
        :func:`smcjax._tuning.constraints.rank_key`).
    constraints : dict or None
        With ``[tuning] constraints``: which hold at ``gains`` and by how much
        (:func:`smcjax._spec.schema.constraint_report`; ``cost`` is then the objective
        without them). ``feasible`` False: no particle met them and ``gains`` are the least
        violating.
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
    constraints: dict | None = None

    @property
    def feasible(self) -> bool:
        """Whether ``gains`` meet every constraint (True without constraints)."""
        return self.constraints is None or self.constraints["feasible"]

    def to_json(self) -> dict:
        """The GAINS.json document (schema ``smcjax.gains/1``); with constraints it records
        ``feasible`` and the ``constraints`` report after ``cost``."""
        checked = (
            {}
            if self.constraints is None
            else {"feasible": self.feasible, "constraints": self.constraints}
        )
        return gains_document(
            self.scenario,
            self.gains,
            smcjax_version=__version__,
            tuned=list(self.names),
            cost=self.cost,
            objective=self.scenario.tuning.objective,
            **checked,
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


# A tuned gain within this fraction of its search range (in search coordinates: log10 for a
# log-scale gain) of a bound counts as on it.
AT_BOUND_TOLERANCE = 1e-3


def objective_text(objective: str, weights: dict) -> str:
    """The objective's name with its weighted terms: ``ise + 0.1 x chattering`` (what
    :func:`smcjax._tuning.cost.objective_value` adds up)."""
    terms = [f"{weight:g} x {name}" for name, weight in weights.items()]
    return " + ".join([objective, *terms])


def gains_at_bounds(scenario, gains: dict, tolerance: float | None = None) -> list:
    """The tuned gains that sit on a ``[tuning]`` bound: a search that ends there may have
    been stopped by the box, not by the objective (widen the bounds to know).

    Returns one ``{"gain", "value", "bound" ("lower" or "upper"), "limit"}`` per such gain:
    within ``tolerance`` (default :data:`AT_BOUND_TOLERANCE`) of its search range of
    ``limit``, in the search coordinates (``log10`` for the gains in ``log_scale``, as the
    swarm and refinement search them).
    """
    tolerance = AT_BOUND_TOLERANCE if tolerance is None else tolerance
    tuning = scenario.tuning
    found = []
    for name, (lo, hi) in tuning.bounds.items():
        value = float(gains[name])
        scale = math.log10 if name in tuning.log_scale else float
        width = scale(hi) - scale(lo)
        for bound, limit in (("lower", lo), ("upper", hi)):
            if abs(scale(value) - scale(limit)) <= tolerance * width:
                found.append({"gain": name, "value": value, "bound": bound, "limit": limit})
    return found


def _fingerprint(scenario, algorithm, particles, subswarms, iterations, seed, random_factors):
    text = json.dumps(
        [scenario.to_dict(), algorithm, particles, subswarms, iterations, seed, random_factors],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _cost_digest(cost_fn) -> str:
    """SHA-256 of a cost's array leaves (dtype, shape, bytes): what the processes of a
    distributed tune compare beside the fingerprint (a robust grid or the nominal cost)."""
    digest = hashlib.sha256()
    for leaf in jax.tree.leaves(cost_fn):
        if isinstance(leaf, jax.Array | np.ndarray | float | int):
            value = np.ascontiguousarray(np.asarray(leaf))
            digest.update(f"{value.dtype.str}|{value.shape}|".encode())
            digest.update(value.tobytes())
    return digest.hexdigest()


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


def swarm_keys(seed: int) -> tuple[jax.Array, jax.Array]:
    """``(init_key, iteration_key)`` of a seed: the halves of ``PRNGKey(seed)``, split as
    ``optimizer.run`` splits its key; iteration i uses ``fold_in(iteration_key, i)``."""
    key_init, key_iterations = jax.random.split(jax.random.PRNGKey(seed))
    return key_init, key_iterations


class CompiledChunks:
    """Chunks of iterations as compiled programs: ``optimizer.run`` in a ``lax.scan``, the
    swarm's costs evaluated inside it (sharded over ``devices``), as :func:`tune` runs them.

    A chunk of ``chunk`` iterations is one program; a shorter one (the remainder) runs as
    single iterations, so that any iteration count needs at most two programs.
    """

    # What a program too large to compile should try, and one history entry from the value
    # ``optimizer.run`` records per iteration (the best cost).
    too_large_hint = "use fewer --particles or [robust] variants"
    history_entry = float

    def __init__(self, optimizer, cost, seed: int, devices: int, chunk: int):
        self.optimizer, self.cost, self.devices, self.chunk = optimizer, cost, devices, chunk
        self.key_init = swarm_keys(seed)[0]
        # ``optimizer.run`` splits its key into (init, iteration) keys; passing the seed's key
        # makes every chunk use the iteration keys of one long run.
        self.run_key = jax.random.PRNGKey(seed)
        self.programs = {}

    def start(self):
        """A fresh swarm (also the template a checkpoint is checked against)."""
        return self.optimizer.init(self.key_init)

    def advance(self, state, length: int):
        """``(state, best costs, seconds spent compiling)`` after ``length`` iterations."""
        pieces = [length] if length == self.chunk else [1] * length
        history, compile_s = [], 0.0
        for piece in pieces:
            if piece not in self.programs:
                begin = time.perf_counter()
                # Saved with jax.export beside the compilation cache: a second process
                # loads the traced program instead of tracing the closed loop again.
                self.programs[piece] = cached_program(
                    "tune-chunk",
                    functools.partial(_run_chunk, length=piece, devices=self.devices),
                    (self.optimizer, self.cost, self.run_key, state),
                    out_structure=jax.tree.structure((state, 0)),
                    devices=self.devices,
                    statics=(piece, self.devices),
                    compiler_options=compiler_options(self.devices),
                )
                check_compiled(self.programs[piece], "tuning", self.too_large_hint)
                compile_s += time.perf_counter() - begin
            state, chunk_history = self.programs[piece](
                self.optimizer, self.cost, self.run_key, state
            )
            history.extend(self.history_entry(v) for v in np.asarray(chunk_history))
        return state, history, compile_s


@eqx.filter_jit
def _start(optimizer, key):
    """A fresh swarm and the positions to evaluate first."""
    state = optimizer.init(key)
    return state, optimizer.ask(state)


@eqx.filter_jit
def _tell_and_ask(optimizer, key, state, fitness):
    """One ``tell`` and the next positions to evaluate."""
    state = optimizer.tell(key, state, fitness)
    return state, optimizer.ask(state)


class HostSteps:
    """Iterations one at a time, the swarm's costs from ``costs(positions)`` called on the
    host between jitted ``tell``/``ask`` steps.

    For a caller whose costs come from a program it shares with other work: ``smcjax
    reproduce`` evaluates the swarm with the batched rollout that also runs its tables and
    sweeps, so tuning compiles nothing new. Inside :class:`CompiledChunks`' scan the same
    costs would be fused with the update and differ in the last bits.
    """

    def __init__(self, optimizer, costs: Callable[[jax.Array], jax.Array], seed: int):
        self.optimizer, self.costs = optimizer, costs
        self.key_init, self.key_iterations = swarm_keys(seed)
        self.positions = None

    def start(self):
        state, self.positions = _start(self.optimizer, self.key_init)
        return state

    def advance(self, state, length: int):
        """``(state, best costs, 0.0)`` after ``length`` iterations (nothing to compile)."""
        first = int(state.iteration)
        best = []
        for i in range(first, first + length):
            fitness = self.costs(self.positions)
            key = jax.random.fold_in(self.key_iterations, i)
            state, self.positions = _tell_and_ask(self.optimizer, key, state, fitness)
            best.append(state.best_fitness)
        return state, [float(v) for v in best], 0.0


def swarm_search(
    stepper,
    iterations: int,
    chunk: int,
    *,
    state=None,
    history=None,
    on_chunk: Callable | None = None,
):
    """The tuning loop: ``iterations`` of a swarm, ``chunk`` at a time.

    Parameters
    ----------
    stepper : CompiledChunks or HostSteps
        Starts the swarm (``start()``) and runs a chunk of iterations (``advance``).
    iterations, chunk : int
        Total iterations; iterations per chunk (the checkpoint and progress period).
    state, history : optional
        A swarm to continue (a resumed checkpoint) and its best-cost history.
    on_chunk : callable, optional
        ``on_chunk(state, history, length, seconds)`` after each chunk of ``length``
        iterations, ``seconds`` its run time without compilation.

    Returns
    -------
    (state, history, run_s)
        The final swarm, the best cost after each iteration and the seconds spent running.
    """
    if state is None:
        state, history = stepper.start(), []
    history = list(history)
    run_s, done = 0.0, int(state.iteration)
    while done < iterations:
        length = min(chunk, iterations - done)
        begin = time.perf_counter()
        state, best, compile_s = stepper.advance(state, length)
        elapsed = time.perf_counter() - begin - compile_s
        history.extend(best)
        run_s += elapsed
        done += length
        if on_chunk is not None:
            on_chunk(state, history, length, elapsed)
    return state, history, run_s


def tuned_gains(scenario, names, best) -> dict:
    """All controller gains: the scenario's, the tuned ``names`` replaced by ``best``."""
    best = np.asarray(best)
    gains = dict(scenario.controller.gains)
    gains.update({name: float(best[i]) for i, name in enumerate(names)})
    return gains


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

    In a distributed run (:func:`smcjax.initialize_distributed`) every process calls
    ``tune`` with the same arguments (checked: one line otherwise) and gets the same result;
    the checkpoint is written by process 0 (or by every process where its path holds
    ``{process}``) and read by every process.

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
        (:func:`smcjax._tuning.sharding.auto_devices`): one for a small swarm, every core
        from 256 particles or a robust grid of as many rollouts, with the one-device gains,
        cost and history (docs/scaling.md). After
        :func:`smcjax.initialize_distributed` with several processes, ``"auto"`` is every
        process's devices (:func:`smcjax._tuning.sharding.spanning_devices`), robust or not.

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
    distributed = jax.process_count() > 1
    # A robust cost shards too: each device compiles the one-device program of its block
    # (smcjax._tuning.sharding.SHARDED_COMPILER_OPTIONS), so the gains, cost and history are
    # the one-device ones bit for bit (docs/scaling.md, "Same result").
    devices = resolve_devices(devices, particles, rollouts * steps, "particles", rollouts)
    stepper = CompiledChunks(optimizer, cost_fn, seed, devices, checkpoint_every)
    fingerprint = _fingerprint(
        scenario, algorithm, particles, subswarms, iterations, seed, random_factors
    )
    if resume and not checkpoint:
        raise ConfigError("--resume needs --checkpoint FILE")
    if distributed:  # the same run everywhere, or every process stops here with one line
        agree(
            [
                fingerprint,
                _cost_digest(cost_fn),
                devices,
                bool(checkpoint),
                checkpoint_every,
                resume,
            ],
            "the tuning run (scenario, swarm, seed, cost, devices or checkpointing)",
        )
    # In a distributed run each process reads its checkpoint (``{process}`` replaced), and
    # process 0 alone writes one without ``{process}`` (smcjax._tuning.distributed).
    write_to = output_path(checkpoint) if checkpoint else None
    write_to = Path(write_to) if write_to else None
    if resume:
        read_from = Path(input_path(checkpoint))
        if not read_from.exists():
            raise ConfigError(f"no checkpoint to resume at {str(read_from)!r}")
        state, history = _load_checkpoint(read_from, fingerprint, stepper.start())
    else:
        state, history = stepper.start(), []

    def after_chunk(state, history, length, elapsed):
        if checkpoint:
            # Over several processes the swarm is sharded over their devices: every process
            # gathers it (a collective, so all take part), and the writer saves it.
            whole = gather(state) if distributed else state
            if write_to is not None:
                _save_checkpoint(write_to, whole, history, fingerprint)
        if progress is not None:
            progress(len(history), history[-1], length * particles / max(elapsed, 1e-12))

    with compile_events() as events:
        state, history, run_s = swarm_search(
            stepper,
            iterations,
            checkpoint_every,
            state=state,
            history=history,
            on_chunk=after_chunk,
        )
        best = np.asarray(state.best_position)
        report = None
        if getattr(cost_fn, "constrained", False):
            cost, report = constrained_result(
                cost_fn, best, scenario.tuning.constraints, scenario.simulation.t1
            )
        else:
            cost = float(evaluate(cost_fn, jnp.asarray(best)))
    return TuneResult(
        scenario=scenario,
        names=names,
        gains=tuned_gains(scenario, names, best),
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
        constraints=report,
    )
