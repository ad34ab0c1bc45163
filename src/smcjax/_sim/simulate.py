"""Closed-loop rollouts: a pure function of (gains, parameters, x0) that jits, vmaps and
differentiates.

Two modes (``SimulationConfig.mode``):

- ``continuous``: the control is evaluated inside the right-hand side, at every solver stage;
- ``sampled``: zero-order hold at ``sample_time``. At each sample t_k the controller reads the
  state, computes u_k and holds it; the plant (and the actuator) is integrated with u_k over
  the ``sample_time / dt`` substeps until t_{k+1}; the controller's state is updated at the
  sample (``AbstractController.sample_update``: forward Euler, I_{k+1} = I_k + T_s e_k for the
  integral, frozen by the anti-windup rule while saturated), exactly as the real-time loop of
  ``smcjax.bridge`` runs.

Fixed-step rollouts are a ``lax.scan`` over the time grid (the hot path the tuner vmaps;
see ``_solvers``). The ``adaptive`` solver is a reference run: diffrax's ``diffeqsolve`` with
Tsit5 and a PID step-size controller at tight tolerances, saved on the same grid.

A rollout whose state becomes non-finite or exceeds ``divergence_threshold`` is frozen at its
last finite state: ``Solution.diverged`` is set with the time it happened, the metrics keep
what was measured until then, and the trace is NaN from that time on (never silently).
"""

import functools
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.schema import MAX_STEPS as MAX_STEPS
from .._spec.schema import MODES as MODES
from .._spec.schema import check_time_grid
from .closed_loop import ClosedLoop
from .metrics import MetricContext, StepRecord, finalize_metrics, init_metrics, update_metrics
from .solvers import FUSED_SOLVERS, diffrax_solver, fused_step, split

# Scans shorter than this run as one plain lax.scan; longer ones without a trace are cut
# into checkpointed segments (see _scan).
CHECKPOINT_MIN_STEPS = 1024


class SimulationConfig(eqx.Module):
    """Static settings of a rollout (they fix the compiled program).

    Parameters
    ----------
    t1 : float
        Horizon [s]; the grid is t_n = n dt, n = 0..N with N = t1/dt (must be a whole number).
    dt : float
        Step [s].
    solver : str
        ``rk4`` (default), ``euler``, ``heun``, ``midpoint``, ``ralston``, ``tsit5``,
        ``rk4_diffrax`` or ``adaptive`` (continuous mode only).
    mode : str
        ``continuous`` or ``sampled``.
    sample_time : float
        Zero-order-hold period for ``sampled`` (a whole multiple of dt).
    band : float
        Settling band, as a fraction of the manoeuvre (0.02).
    hf_tau : float
        Time constant [s] of the low-pass whose residual is the chattering power (0.1).
    divergence_threshold : float
        |state| above this counts as divergence (1e6).
    rtol, atol : float
        Tolerances of the adaptive reference run.
    """

    t1: float = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    solver: str = eqx.field(static=True, default="rk4")
    mode: str = eqx.field(static=True, default="continuous")
    sample_time: float | None = eqx.field(static=True, default=None)
    band: float = eqx.field(static=True, default=0.02)
    hf_tau: float = eqx.field(static=True, default=0.1)
    divergence_threshold: float = eqx.field(static=True, default=1e6)
    rtol: float = eqx.field(static=True, default=1e-10)
    atol: float = eqx.field(static=True, default=1e-12)

    def __check_init__(self):
        check_time_grid(self.t1, self.dt, self.mode, self.sample_time, self.solver)

    @property
    def num_steps(self) -> int:
        return int(round(self.t1 / self.dt))

    @property
    def substeps(self) -> int:
        return int(round(self.sample_time / self.dt))


class Solution(eqx.Module):
    """A rollout's result.

    Attributes
    ----------
    ts : (N+1,) array, or None without a trace
    states : (N+1, n) array in display coordinates (the plant's ``state_names``)
    u, e, s, reference : (N+1,) arrays
    controller_state : (N+1, n_c) array, the law's state flattened (its ``state_names``:
        ``I`` for the PID-type laws, ``v`` for super-twisting; no column for a law without)
    actuator_state : (N+1, n_a) array, the actuator's output (no column without one)
    estimator_state : (N+1, n_e) array, the estimator's state flattened (its
        ``state_names``; no column without one)
    metrics : dict of scalars (see ``smcjax._sim.metrics``)
    diverged : bool scalar
    divergence_time : scalar, NaN if the rollout did not diverge
    """

    ts: jax.Array | None
    states: jax.Array | None
    u: jax.Array | None
    e: jax.Array | None
    s: jax.Array | None
    reference: jax.Array | None
    controller_state: jax.Array | None
    actuator_state: jax.Array | None
    estimator_state: jax.Array | None
    metrics: dict
    diverged: jax.Array
    divergence_time: jax.Array


class _Trace(NamedTuple):
    state: jax.Array
    record: StepRecord
    reference: jax.Array


class _Carry(NamedTuple):
    # The closed-loop state: one (n,) array, or the tuple of its n components where the law
    # is kept (:func:`_apart`; :func:`_state` stacks them).
    z: jax.Array | tuple
    metrics: object
    alive: jax.Array
    divergence_time: jax.Array
    solver_state: object
    # The sensor's delay line (smcjax._sim.sensor), None without a delay.
    buffer: object = None


def _metric_context(system, params, z0, config):
    x0 = z0[: system.layout.plant_size]
    y0 = system.plant.output(x0, params)
    return MetricContext(
        y0=y0,
        y_final=system.reference.final_value(config.t1),
        scale=system.reference.settle_scale(y0, config.t1),
        t1=config.t1,
        dt=config.dt,
        band=config.band,
        hf_tau=config.hf_tau,
        boundary=system.controller.boundary,
        g_threshold=system.plant.singularity_threshold(system.model_params(params)),
    )


def _apart(system, config) -> bool:
    """Whether the scan carries the closed-loop state as the tuple of its components.

    Stepped as one (n,) carry, a step's new state is one concatenate, and XLA:CPU fuses the
    whole step into it: each of its n parts evaluates its own copy of every term it reads, the
    law's output at every stage included. Carried apart, the components are n outputs and XLA
    keeps a costly term that several of them read (it never copies an expensive operation
    into several consumers), at the price of a fusion a term. The law's ``keep_control``
    says which pays (benchmarks/README.md, "Every example scenario"). The arithmetic is the
    same either way; where XLA contracts a multiply and an add into one rounding may not be,
    so the values agree to rounding (tests/core/test_simulate.py).
    """
    return config.solver in FUSED_SOLVERS and system.controller.keep_control


def _carried(z, apart: bool):
    """``z`` as the carry holds it (:func:`_apart`)."""
    return split(z) if apart else z


def _state(carry):
    """The carry's closed-loop state z as one (n,) array."""
    return jnp.stack(carry.z) if isinstance(carry.z, tuple) else carry.z


def _is_bad(z, threshold):
    """Whether z (an array or the tuple of its components) has a non-finite component or one
    beyond ``threshold`` in magnitude."""
    if not isinstance(z, tuple):
        return ~jnp.all(jnp.isfinite(z)) | jnp.any(jnp.abs(z) > threshold)
    return functools.reduce(
        jnp.logical_or, [~jnp.isfinite(c) | (jnp.abs(c) > threshold) for c in z]
    )


def _select(flag, new, old):
    return jax.tree.map(lambda a, b: jnp.where(flag, a, b), new, old)


def _trapezoid_weight(n, config):
    return jnp.where(n == 0, 0.5 * config.dt, config.dt)


def _advance(carry, z_new, t_next, n, record, ctx, config):
    """Fold the record at step n, accept z_new (held as the carry holds z) unless it
    diverged."""
    metrics = _select(
        carry.alive,
        update_metrics(carry.metrics, record, _trapezoid_weight(n, config), ctx),
        carry.metrics,
    )
    bad = _is_bad(z_new, config.divergence_threshold)
    newly_bad = carry.alive & bad
    return carry._replace(
        z=_select(carry.alive & ~bad, z_new, carry.z),
        metrics=metrics,
        alive=carry.alive & ~bad,
        divergence_time=jnp.where(newly_bad, t_next, carry.divergence_time),
    )


def _trace_entry(system, carry, record, t, params):
    nan_if_dead = jnp.where(carry.alive, 1.0, jnp.nan)
    n = system.layout.plant_size
    z = _state(carry)
    display = system.plant.to_display(z[:n], params)
    record = jax.tree.map(lambda v: v * nan_if_dead, record)._replace(t=t)
    return _Trace(
        state=jnp.concatenate([display, z[n:]]) * nan_if_dead,
        record=record,
        reference=system.reference(t)[0] * nan_if_dead,
    )


def _scan(body, carry, num, save_trace):
    """``lax.scan(body, carry, jnp.arange(num))``, in O(sqrt(N)) memory under reverse mode.

    Reverse mode stores every step's residuals (0.6-0.7 kB per step for the sampled pendulum,
    benchmarks/results/memory.md), so memory grows with the horizon: 10^7 steps over four
    robust corners need 24 GB. Without a
    trace (what the tuner and refinement differentiate), the N steps run instead as about
    sqrt(N) segments of about sqrt(N) steps, each segment under ``jax.checkpoint``: the
    forward pass keeps only the carry at each segment's start, and the backward pass
    recomputes one segment at a time, so at most one segment's residuals are alive. This is
    the two-level form of the recursive checkpointing of diffrax's
    ``RecursiveCheckpointAdjoint``; it costs one extra forward rollout and gives the same
    gradient up to rounding. The step indices are made inside each segment (no N-long
    array), and without differentiation the segments are the same steps in the same order,
    so the values are unchanged bit for bit.
    """
    if save_trace or num < CHECKPOINT_MIN_STEPS:
        return jax.lax.scan(body, carry, jnp.arange(num))
    length = math.isqrt(num - 1) + 1  # ceil(sqrt(num))
    segments = num // length

    @jax.checkpoint
    def segment(carry, first):
        return jax.lax.scan(body, carry, first + jnp.arange(length))[0], None

    carry, _ = jax.lax.scan(segment, carry, jnp.arange(segments) * length)
    if segments * length < num:
        carry, _ = jax.lax.scan(body, carry, jnp.arange(segments * length, num))
    return carry, None


def _sensor_inputs(system, carry, params, index):
    """``(xi, held, buffer)`` at sample (or step) ``index``: the sensor's draw, the delayed
    reading the law uses (None when it reads the current state), the delay line after it;
    all None without a sensor."""
    sensor = system.sensor
    if sensor is None:
        return None, None, None
    xi = sensor.draw(index)
    if sensor.delay == 0:
        return xi, None, None
    held, buffer = sensor.delayed(carry.buffer, system.reading(_state(carry), params, xi))
    return xi, held, buffer


def _first_buffer(system, z0, params):
    sensor = system.sensor
    if sensor is None or sensor.delay == 0:
        return None
    return sensor.init_buffer(system.reading(z0, params, sensor.draw(0)))


def _start(system, z0, params, solver_state, apart):
    """The scan's first carry: z0, no metrics yet, alive, the sensor's delay line."""
    return _Carry(
        _carried(z0, apart),
        init_metrics(),
        jnp.asarray(True),
        jnp.asarray(jnp.nan),
        solver_state,
        _first_buffer(system, z0, params),
    )


def _continuous_loop(system, gains, params, z0, config, ctx, save_trace):
    """``(body, carry, length)`` of the continuous rollout's scan over the N steps."""
    dt = config.dt
    apart = _apart(system, config)

    def field(t, z, xi=None, held=None):
        return system.vector_field(t, z, gains, params, xi, held)

    if config.solver in FUSED_SOLVERS:
        solver, terms, solver_state = None, None, None
    else:
        import diffrax

        solver = diffrax_solver(config.solver)()
        terms = diffrax.ODETerm(lambda t, z, args: field(t, z, *args))
        start = _Carry(z0, None, None, None, None, _first_buffer(system, z0, params))
        first = _sensor_inputs(system, start, params, 0)
        solver_state = solver.init(terms, 0.0, dt, z0, first[:2])

    def body(carry, n):
        t = n * dt
        xi, held, buffer = _sensor_inputs(system, carry, params, n)
        z = _state(carry)
        control = system.control(t, z, gains, params, xi, held)
        record = system.record(t, z, control.u, control.rate, gains, params)
        if solver is None:
            k1 = system.rate(t, z, control.u, control.rate, params)

            def stage(tt, zz):
                return field(tt, zz, xi, held)

            step_field = field if system.sensor is None else stage
            z_new = fused_step(config.solver, step_field, t, z, dt, k1, system.plant.keep_stages)
            z_new = z_new if apart else jnp.stack(z_new)
            new_state = None
        else:
            z_new, _, _, new_state, _ = solver.step(
                terms, t, t + dt, z, (xi, held), carry.solver_state, False
            )
        out = _trace_entry(system, carry, record, t, params) if save_trace else None
        carry = _advance(carry, z_new, t + dt, n, record, ctx, config)
        if solver is not None:
            carry = carry._replace(solver_state=new_state)
        if buffer is not None:
            carry = carry._replace(buffer=buffer)
        return carry, out

    return body, _start(system, z0, params, solver_state, apart), config.num_steps


def _sampled_loop(system, gains, params, z0, config, ctx, save_trace):
    """``(body, carry, length)`` of the sampled rollout's scan over the N / m samples;
    each step of it writes the m substeps' trace rows (:func:`_trace_rows`)."""
    dt, m = config.dt, config.substeps
    ts_sample = config.sample_time
    apart = _apart(system, config)

    if config.solver in FUSED_SOLVERS:
        solver, terms = None, None
    else:
        import diffrax

        solver = diffrax_solver(config.solver)()
        terms = diffrax.ODETerm(lambda t, z, u: system.held_vector_field(t, z, u, params))

    def sample_body(carry, k):
        t_k = k * ts_sample
        xi, held, buffer = _sensor_inputs(system, carry, params, k)
        if system.sensor is not None and held is None:
            # The law reads the sample's reading, held over the sample: the same one the
            # estimator's update takes.
            held = system.reading(_state(carry), params, xi)
        control = system.control(t_k, _state(carry), gains, params, xi, held)
        u = control.u
        solver_state = (
            None if solver is None else solver.init(terms, t_k, t_k + dt, _state(carry), u)
        )

        def substep(inner, j):
            carry, solver_state = inner
            n = k * m + j
            t = n * dt
            z = _state(carry)
            record = system.record(t, z, u, control.rate, gains, params)
            if solver is None:

                def held(tt, zz):
                    return system.held_vector_field(tt, zz, u, params)

                z_new = fused_step(
                    config.solver, held, t, z, dt, held(t, z), system.plant.keep_stages
                )
                z_new = z_new if apart else jnp.stack(z_new)
            else:
                z_new, _, _, solver_state, _ = solver.step(
                    terms, t, t + dt, z, u, solver_state, False
                )
            out = _trace_entry(system, carry, record, t, params) if save_trace else None
            carry = _advance(carry, z_new, t + dt, n, record, ctx, config)
            return (carry, solver_state), out

        if m == 1:
            # One substep per sample (every example scenario): without an inner loop the law,
            # the record and the first RK stage read one state, so XLA evaluates their shared
            # terms (the pendulum's sin and cos, the tank's cube root) once.
            (carry, _), out = substep((carry, solver_state), 0)
            out = None if out is None else jax.tree.map(lambda a: a[None], out)
        else:
            (carry, _), out = jax.lax.scan(substep, (carry, solver_state), jnp.arange(m))
        # The controller's state update at the sample (gated by the anti-windup rule).
        z = system.sample_update(_state(carry), control, ts_sample, carry.alive, gains)
        carry = carry._replace(z=_carried(z, apart))
        if buffer is not None:
            carry = carry._replace(buffer=buffer)
        return carry, out

    return sample_body, _start(system, z0, params, None, apart), config.num_steps // m


def _trace_rows(trace, config):
    """The scan's stacked trace as one row per grid step (a sampled scan stacks its samples'
    m substeps)."""
    if config.mode == "continuous":
        return trace
    return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:]), trace)


def _adaptive(system, gains, params, z0, config, ctx, save_trace):
    import diffrax

    ts = jnp.linspace(0.0, config.t1, config.num_steps + 1)
    term = diffrax.ODETerm(lambda t, z, args: system.vector_field(t, z, gains, params))
    sol = diffrax.diffeqsolve(
        term,
        diffrax.Tsit5(),
        0.0,
        config.t1,
        config.dt,
        z0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=config.rtol, atol=config.atol),
        max_steps=1_000_000,
        throw=False,
    )

    def body(carry, inputs):
        n, z_next = inputs
        t = n * config.dt
        z = _state(carry)
        control = system.control(t, z, gains, params)
        record = system.record(t, z, control.u, control.rate, gains, params)
        out = _trace_entry(system, carry, record, t, params) if save_trace else None
        return _advance(carry, z_next, t + config.dt, n, record, ctx, config), out

    carry = _Carry(z0, init_metrics(), jnp.asarray(True), jnp.asarray(jnp.nan), None)
    carry, trace = jax.lax.scan(body, carry, (jnp.arange(config.num_steps), sol.ys[1:]))

    return carry, trace


def rollout(
    system: ClosedLoop,
    gains: dict,
    params,
    x0,
    config: SimulationConfig,
    *,
    save_trace: bool = True,
) -> Solution:
    """Simulate the closed loop from ``x0`` (display coordinates, e.g. the tank's level).

    Pure and traceable: wrap it in ``jax.jit`` / ``jax.vmap`` / ``jax.grad`` (``config`` and
    ``save_trace`` are static). ``smcjax.simulate`` is the jitted front end.

    Parameters
    ----------
    system : ClosedLoop
    gains : dict of str to scalar
        The controller's gains (``system.controller.gain_names``).
    params : NamedTuple
        The true plant's parameters (the controller's model is
        ``system.model_params(params)``).
    x0 : array
        Initial plant state in display coordinates. The loop's own states start at their
        owners' ``init_state`` (the integral at 0).
    config : SimulationConfig
    save_trace : bool
        Keep the per-step trace (False while tuning: O(state) memory).
    """
    system, params, z0, ctx = _prepare(system, params, x0, config, gains)
    if config.solver == "adaptive":
        if system.sensor is not None:
            raise ValueError("solver 'adaptive' runs without a sensor: its draws are per step")
        carry, trace = _adaptive(system, gains, params, z0, config, ctx, save_trace)
    else:
        body, carry, length = _loop(system, gains, params, z0, config, ctx, save_trace)
        carry, trace = _scan(body, carry, length, save_trace)
        if save_trace:
            trace = _trace_rows(trace, config)
    return _finish(system, gains, params, config, ctx, carry, trace, save_trace)


def _prepare(system, params, x0, config, gains):
    """``(system, params, z0, ctx)``: what every step reads, computed once before the loop."""
    # Coefficients derived from the parameters, once, outside the loop (AbstractPlant.prepare).
    params = system.plant.prepare(params)
    if system.model is not None:
        system = eqx.tree_at(lambda s: s.model, system, system.plant.prepare(system.model))
    x0 = system.plant.to_state(jnp.asarray(x0, dtype=float), params)
    xi = None if system.sensor is None else system.sensor.draw(0)
    z0 = system.initial_state(x0, params, xi, gains)
    return system, params, z0, _metric_context(system, params, z0, config)


def _loop(system, gains, params, z0, config, ctx, save_trace):
    """``(body, carry, length)`` of a fixed-step rollout's scan."""
    loop = _continuous_loop if config.mode == "continuous" else _sampled_loop
    return loop(system, gains, params, z0, config, ctx, save_trace)


def _finish(system, gains, params, config, ctx, carry, trace, save_trace):
    """The :class:`Solution` from the scan's last carry and its trace (one row per step)."""
    # The last grid point t1 closes the trapezoid.
    per_sample = config.substeps if config.mode == "sampled" else 1
    xi, held, _ = _sensor_inputs(system, carry, params, config.num_steps // per_sample)
    control = system.control(config.t1, _state(carry), gains, params, xi, held)
    record = system.record(config.t1, _state(carry), control.u, control.rate, gains, params)
    metrics = _select(
        carry.alive, update_metrics(carry.metrics, record, 0.5 * config.dt, ctx), carry.metrics
    )
    diverged = ~carry.alive
    metrics = finalize_metrics(metrics, ctx, diverged)
    metrics["diverged"] = diverged
    metrics["divergence_time"] = carry.divergence_time

    if not save_trace:
        return Solution(*([None] * 9), metrics, diverged, carry.divergence_time)
    last = _trace_entry(system, carry, record, jnp.asarray(config.t1, dtype=float), params)
    full = jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), trace, last)
    layout = system.layout
    n, c = layout.plant_size, layout.controller.size
    return Solution(
        ts=jnp.arange(config.num_steps + 1) * config.dt,
        states=full.state[:, :n],
        u=full.record.u,
        e=full.record.e,
        s=full.record.s,
        reference=full.reference,
        controller_state=full.state[:, n : n + c],
        actuator_state=full.state[:, n + c : n + c + layout.actuator.size],
        estimator_state=full.state[:, n + c + layout.actuator.size :],
        metrics=metrics,
        diverged=diverged,
        divergence_time=carry.divergence_time,
    )


_jitted_rollout = eqx.filter_jit(rollout)

# A traced rollout at least this long runs in pieces when a caller asks for progress
# (about a second of stepping on one CPU core); a shorter one runs whole.
PROGRESS_MIN_STEPS = 100_000
# The pieces of such a rollout: about this many, so that progress moves about every 1 %.
PROGRESS_PIECES = 100


@eqx.filter_jit
def _first_carry(system, gains, params, x0, config):
    """The scan's first carry, for a rollout run in pieces."""
    system, params, z0, ctx = _prepare(system, params, x0, config, gains)
    return _loop(system, gains, params, z0, config, ctx, True)[1]


@eqx.filter_jit
def _run_piece(system, gains, params, x0, config, carry, first, length):
    """Scan steps ``first .. first + length - 1`` from ``carry``, then finish as if they were
    the last: ``(carry, solution)``, the solution's trace being these steps' rows and the
    closing row at t1 from their last carry.

    The program is :func:`rollout`'s own (the same body on the same step indices, its trace
    consumed by the same closing code), so XLA compiles the body alike and the pieces give
    the whole scan's values bit for bit; a scan whose trace leaves the program unclosed
    compiled differently and did not. A one-step piece (a scan XLA removes) may differ too.
    """
    system, params, z0, ctx = _prepare(system, params, x0, config, gains)
    body, _, _ = _loop(system, gains, params, z0, config, ctx, True)
    carry, trace = jax.lax.scan(body, carry, first + jnp.arange(length))
    solution = _finish(system, gains, params, config, ctx, carry, _trace_rows(trace, config), True)
    return carry, eqx.tree_at(lambda sol: sol.ts, solution, None)


def piece_lengths(length: int, pieces: int) -> list:
    """About ``pieces`` lengths of at least 2 that sum to ``length`` (at least 2): equal ones
    (a divisor near ``length / pieces``: one compiled piece) when there is one, else equal
    ones and a longer last one (two). A piece of one step is never made: XLA removes a scan
    of one step, and the program would differ from the whole scan's."""
    target = max(2, length // pieces)
    for size in range(target, 2 * target + 1):
        if length % size == 0:
            return [size] * (length // size)
    count = length // target
    return [target] * (count - 1) + [length - target * (count - 1)]


def _simulate_in_pieces(system, gains, params, x0, config, progress) -> Solution:
    carry = _first_carry(system, gains, params, x0, config)
    per_sample = config.substeps if config.mode == "sampled" else 1
    pieces, first = [], 0
    for size in piece_lengths(config.num_steps // per_sample, PROGRESS_PIECES):
        carry, piece = _run_piece(
            system, gains, params, x0, config, carry, jnp.asarray(first), size
        )
        pieces.append(piece)
        first += size
        jax.block_until_ready(carry)
        progress(first * per_sample, config.num_steps)
    last = pieces[-1]

    def rows(field):
        # Each piece's rows without its closing row, then the last piece's closing row.
        parts = [getattr(piece, field)[:-1] for piece in pieces[:-1]]
        return jnp.concatenate([*parts, getattr(last, field)])

    return Solution(
        ts=jnp.arange(config.num_steps + 1) * config.dt,
        states=rows("states"),
        u=rows("u"),
        e=rows("e"),
        s=rows("s"),
        reference=rows("reference"),
        controller_state=rows("controller_state"),
        actuator_state=rows("actuator_state"),
        estimator_state=rows("estimator_state"),
        metrics=last.metrics,
        diverged=last.diverged,
        divergence_time=last.divergence_time,
    )


def simulate(system, gains, params, x0, config, *, save_trace=True, progress=None) -> Solution:
    """Jitted :func:`rollout`. Gains, parameters and x0 are traced (changing them does not
    recompile); the system's settings and ``config`` are static.

    ``progress``, optional: called as ``progress(steps_done, steps)`` while a long fixed-step
    rollout with its trace (:data:`PROGRESS_MIN_STEPS` steps or more) runs. The scan then runs
    in about :data:`PROGRESS_PIECES` jitted pieces, each continuing the last one's carry on
    the same step indices, with the same result bit for bit (:func:`_run_piece`;
    tests/core/test_cli.py compares them); a shorter, traceless or adaptive rollout runs
    whole and reports nothing.
    """
    gains = {name: jnp.asarray(value, dtype=float) for name, value in gains.items()}
    params = jax.tree.map(lambda v: jnp.asarray(v, dtype=float), params)
    x0 = jnp.asarray(x0, dtype=float)
    pieces = (
        progress is not None
        and save_trace
        and config.solver != "adaptive"
        and config.num_steps >= PROGRESS_MIN_STEPS
    )
    if pieces:
        return _simulate_in_pieces(system, gains, params, x0, config, progress)
    return _jitted_rollout(system, gains, params, x0, config, save_trace=save_trace)
