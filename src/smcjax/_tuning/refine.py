"""Gradient refinement of tuned gains: optax steps on the closed-loop cost.

The swarm finds the basin; a gradient method then walks to the bottom of it. The gradient of
the tuner's own objective is taken through the whole fixed-step rollout (``jax.value_and_grad``
of :func:`smcjax.rollout`'s cost), and an optax optimiser (Adam by default) follows it.

Bounds
    The gains stay inside their ``[tuning]`` bounds by a logistic reparametrisation: each tuned
    gain is g = c^-1(c(lo) + (c(hi) - c(lo)) sigmoid(z)), where c is log10 for the gains in
    ``log_scale`` and the identity for the others (the swarm's search coordinates,
    :class:`smcjax.optim.Bounds`), and the optimiser moves the unconstrained z
    (``Bounds.from_unconstrained``). A start gain on a bound is moved 1e-6 of the box inside
    it (``Bounds.to_unconstrained``).
Gradient
    ``gradient="reverse"`` (default) is plain ``jax.value_and_grad``: it stores every step's
    residuals (about 4 MiB for a 10,000-step rollout) and replays the scan backwards, and
    costs about 3 forward rollouts on CPU (``benchmarks/results/refine.md``).
    ``gradient="forward"`` computes the D partial derivatives in forward mode instead, one
    ``jax.vmap`` of D ``jax.jvp`` lanes wrapped in a ``jax.custom_vjp`` so that
    ``jax.value_and_grad`` returns them (:func:`forward_mode`): O(D) memory, no stored
    trajectory, for large robust grids, at 4 to 25 forward rollouts. Both are the exact
    derivative of the same program.
Sign switching
    With ``switching = "sign"`` the loop chatters and the cost is rough in the gains at the
    scale of the chattering: its gradient carries no information. Refinement then follows the
    gradient of a smooth surrogate, the same scenario with ``switching = "tanh"`` and the same
    boundary phi, while every iterate is still judged, and the result chosen, by the real sign
    law's cost.
Never worse
    Every iterate's real cost is recorded (``history``) and the best one is returned; if none
    is strictly below the start cost, the start gains are returned unchanged. A step that
    lands on a diverged rollout (or a non-finite gradient) is rejected: refinement goes back
    to the best point so far, halves its step and restarts the optimiser's moments.
Constraints
    With ``[tuning] constraints`` every iterate is judged by the swarm's rank key (Deb's rules,
    :mod:`smcjax._tuning.constraints`): the returned gains are never less feasible than the
    start, and never costlier where both are feasible. The gradient followed is that of the
    smooth exterior penalty ``J + mu J_0 sum_i v_i^2`` of the normalised violations
    (:class:`smcjax._tuning.cost.PenalisedCost`, ``mu`` = :data:`PENALTY_WEIGHT`, ``J_0`` the
    start's objective), of the tanh surrogate where there is one. Times on the grid
    (settling, rise, reaching) are piecewise constant in the gains: their gradient is zero, so
    such a constraint is kept by the judge (a step that breaks it is never returned), not
    steered towards.
Scaling
    The optimiser sees the cost divided by its start value, so learning rates and the
    gradient clipping (``optax.clip_by_global_norm``, before every first-order optimiser;
    L-BFGS bounds its steps by its line search instead) do not depend on the cost's units.
"""

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._jax_setup import compile_events
from .._sim.simulate import piece_lengths
from .._spec.errors import ConfigError
from .._spec.schema import (
    GAINS_SCHEMA,
    Scenario,
    gains_document,
    scenario_from_dict,
    scenario_from_gains_document,
)
from .._spec.text import quoted
from .._version import __version__
from .constraints import PENALTY_WEIGHT
from .cost import PenalisedCost, as_data, constrained_result, make_cost
from .resources import check_compiled
from .tune import search_bounds

OPTIMIZERS = ("adam", "adamw", "nadam", "rmsprop", "sgd", "lbfgs")
# Far above any useful refinement (the default is 200): a typo such as --steps 10**9 is
# refused at once instead of running for days.
MAX_STEPS = 1_000_000
DEFAULT_LEARNING_RATES = {
    "adam": 0.05,
    "adamw": 0.05,
    "nadam": 0.05,
    "rmsprop": 0.01,
    "sgd": 0.1,
    "lbfgs": None,  # the zoom line search chooses the step
}
GRADIENT_MODES = ("forward", "reverse")
SURROGATE_SWITCHING = "tanh"
# A refinement of at least this much work (iterates x rollout steps x rollouts per cost)
# runs in pieces when a caller asks for progress: about 20 s of stepping on one CPU core (the
# examples refine at about 10^6 per second); a shorter one runs whole, compiled once.
PROGRESS_MIN_WORK = 20_000_000
# About this many pieces (each one closes with two real-cost evaluations, about 1 % of work).
PROGRESS_PIECES = 20


@dataclasses.dataclass
class RefineResult:
    """What a refinement found.

    Attributes
    ----------
    gains : dict
        All controller gains after refinement (the start gains if nothing improved).
    start_cost, final_cost : float
        The real cost (the sign law's, with a surrogate) of the start and returned gains,
        each re-evaluated by a single forward evaluation; ``final_cost <= start_cost``
        without constraints. With ``[tuning] constraints`` they are the objective without the
        constraints, and the returned gains are the better by Deb's rules (a feasible result
        may cost more than an infeasible start).
    history : list of float
        The real cost of every iterate: before step 1, ..., before step ``steps``, and the
        final iterate (``steps + 1`` values; ``inf`` where a rollout diverged).
    grad_norm : float
        Global norm of the optimised gradient (surrogate cost over its start value, with
        respect to the unconstrained variables, before clipping) at the returned gains.
    best_step : int
        Index in ``history`` of the returned gains (0: the start gains).
    surrogate : dict or str or None
        ``{"switching": "tanh", "boundary": phi}`` when the sign law was replaced for the
        gradient, ``"custom"`` for a caller's ``surrogate_fn``, None when the gradient is
        the real cost's.
    timing : dict
        ``compile_s`` and ``run_s`` (without compilation).
    constraints, start_constraints : dict or None
        With ``[tuning] constraints``: the constraint reports of the returned and the start
        gains (:func:`smcjax._spec.schema.constraint_report`).
    """

    scenario: Scenario
    names: tuple
    start_gains: dict
    gains: dict
    start_cost: float
    final_cost: float
    history: list
    grad_norm: float
    best_step: int
    steps: int
    optimizer: str
    learning_rate: float | None
    clip_norm: float
    gradient: str
    surrogate: dict | str | None
    timing: dict
    document: dict | None = None
    constraints: dict | None = None
    start_constraints: dict | None = None

    @property
    def improved(self) -> bool:
        """Whether an iterate beat the start (by cost, or by Deb's rules with constraints)."""
        return self.best_step > 0

    @property
    def feasible(self) -> bool:
        """Whether the returned gains meet every constraint (True without constraints)."""
        return self.constraints is None or self.constraints["feasible"]

    def to_json(self) -> dict:
        """The REFINED.json document: the gains schema (``smcjax.gains/1``) plus
        ``refinement``. Started from a GAINS.json document, its other keys (the tuning run's
        provenance) are kept; a stale ``robust`` report is dropped."""
        doc = dict(self.document or {})
        doc.pop("robust", None)
        for stale in ("feasible", "constraints"):
            doc.pop(stale, None)
        checked = (
            {}
            if self.constraints is None
            else {"feasible": self.feasible, "constraints": self.constraints}
        )
        doc.update(
            gains_document(
                self.scenario,
                self.gains,
                smcjax_version=__version__,
                tuned=list(self.names),
                cost=self.final_cost,
                objective=self.scenario.tuning.objective,
                **checked,
                refinement={
                    "start_cost": self.start_cost,
                    "final_cost": self.final_cost,
                    "steps": self.steps,
                    "grad_norm": self.grad_norm,
                    "history": list(self.history),
                    "history_of": "real cost of each iterate (steps + 1 values)",
                    "best_step": self.best_step,
                    "start_gains": dict(self.start_gains),
                    "optimizer": self.optimizer,
                    "learning_rate": self.learning_rate,
                    "clip_norm": self.clip_norm,
                    "gradient": self.gradient,
                    "surrogate": self.surrogate,
                    "timing": dict(self.timing),
                },
            )
        )
        return doc


def forward_mode(fn):
    """``fn`` (vector -> scalar) with its reverse-mode derivative computed in forward mode.

    ``jax.value_and_grad(forward_mode(fn))(x)`` evaluates ``fn`` and its derivatives along
    the D unit vectors in one ``jax.vmap`` of ``jax.jvp``, in O(D) memory. Each vmap lane also
    recomputes the primal: the lanes are then uniform vectors, which XLA runs faster than one
    scalar primal beside D tangents.
    """

    @jax.custom_vjp
    def wrapped(x):
        return fn(x)

    def forward(x):
        basis = jnp.eye(x.shape[-1], dtype=x.dtype)
        values, slopes = jax.vmap(lambda p, t: jax.jvp(fn, (p,), (t,)))(
            jnp.broadcast_to(x, basis.shape), basis
        )
        return values[0], slopes

    def backward(slopes, cotangent):
        return (cotangent * slopes,)

    wrapped.defvjp(forward, backward)
    return wrapped


def make_gradient_transformation(optimizer: str, lr: float | None, clip_norm: float):
    """The optax transformation: clipping then the optimiser (L-BFGS: its line search)."""
    if optimizer == "lbfgs":
        return optax.lbfgs(learning_rate=lr)
    factory = {
        "adam": optax.adam,
        "adamw": optax.adamw,
        "nadam": optax.nadam,
        "rmsprop": optax.rmsprop,
        "sgd": optax.sgd,
    }[optimizer]
    return optax.chain(optax.clip_by_global_norm(clip_norm), factory(lr))


def surrogate_scenario(scenario: Scenario) -> Scenario | None:
    """The smooth stand-in for a sign-switching scenario (tanh, same phi); None otherwise.
    An implicit switching term needs none: its sign is resolved as a saturation, continuous
    in the state (docs/derivations.md, "Implicit discretisation")."""
    implicit = scenario.controller.settings.get("discretisation") == "implicit"
    if scenario.controller.switching != "sign" or implicit:
        return None
    data = scenario.to_dict()
    data["controller"]["switching"] = SURROGATE_SWITCHING
    return scenario_from_dict(data, source=scenario.source)


def _scenario_and_document(source, path=None) -> tuple[Scenario, dict | None]:
    if isinstance(source, Scenario):
        return source, None
    if not isinstance(source, dict) or source.get("schema") != GAINS_SCHEMA:
        found = source.get("schema") if isinstance(source, dict) else type(source).__name__
        raise ConfigError(
            f"refine needs a Scenario or a gains document of schema {GAINS_SCHEMA!r}, "
            f"got {quoted(found)}"
        )
    scenario, _ = scenario_from_gains_document(source, path or "the gains document")
    return scenario, source


def _check_settings(steps, optimizer, lr, clip_norm, gradient):
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_STEPS:
        shown = f"{steps:.4g}" if isinstance(steps, int) and steps > MAX_STEPS else repr(steps)
        raise ConfigError(f"steps must be a whole number >= 1 and <= {MAX_STEPS:,}, got {shown}")
    if optimizer not in OPTIMIZERS:
        raise ConfigError(f"unknown optimizer {optimizer!r}; valid: {', '.join(OPTIMIZERS)}")
    if gradient not in GRADIENT_MODES:
        raise ConfigError(
            f"unknown gradient mode {gradient!r}; valid: {', '.join(GRADIENT_MODES)}"
        )
    for name, value in (("learning rate", lr), ("clip norm", clip_norm)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(f"the {name} must be a positive number, got {value}")


class _Refinement(NamedTuple):
    """The refinement's scan: its first carry, its step and its closing evaluation."""

    start: Callable
    step: Callable
    finish: Callable


def _refinement(real_cost, surrogate_cost, bounds, settings, optimizer, gradient) -> _Refinement:
    """The pieces of :func:`_run`, traced inside a jitted function.

    ``start(z0)`` is the first carry, ``step(carry, index)`` one iterate (``(carry, (real
    cost, gradient norm))``), ``finish(carry, start_vector)`` the best gains so far, their
    iterate and the real costs of the start and of them. ``surrogate_cost`` None means the
    real cost's gradient.
    """
    same_cost = surrogate_cost is None
    surrogate_cost = real_cost if same_cost else surrogate_cost
    transformation = make_gradient_transformation(optimizer, settings["lr"], settings["clip_norm"])
    to_gains = bounds.from_unconstrained

    def objective(z):
        return surrogate_cost(to_gains(z))

    value_and_grad = jax.value_and_grad(
        forward_mode(objective) if gradient == "forward" else objective
    )

    def step(carry, index):
        z, state, step_scale, scale, best = carry
        value, grad = value_and_grad(z)
        real = value if same_cost else real_cost(to_gains(z))
        # The optimiser sees the cost over its value at the start (iterate 0).
        usable = jnp.isfinite(value) & (value > 0)
        scale = jnp.where(index == 0, jnp.where(usable, value, 1.0), scale)
        grad = grad / scale
        grad_norm = optax.tree.norm(grad)
        ok = jnp.isfinite(value) & jnp.isfinite(real) & jnp.isfinite(grad_norm)
        real = jnp.where(ok, real, jnp.inf)
        # Iterate 0 is the start point itself (up to the round trip through z).
        better = (index > 0) & (real < best["cost"])
        candidate = {"z": z, "cost": real, "index": index}
        best = jax.tree.map(lambda new, old: jnp.where(better, new, old), candidate, best)
        updates, new_state = transformation.update(
            grad,
            state,
            z,
            value=value / scale,
            grad=grad,
            value_fn=lambda w: objective(w) / scale,
        )
        # A rejected step returns to the best point with half the step, moments reset.
        z_next = jnp.where(ok, z + step_scale * updates, best["z"])
        new_state = jax.tree.map(
            lambda a, b: jnp.where(ok, a, b), new_state, transformation.init(best["z"])
        )
        step_scale = jnp.where(ok, step_scale, 0.5 * step_scale)
        return (z_next, new_state, step_scale, scale, best), (real, grad_norm)

    def start(z0):
        best = {"z": z0, "cost": jnp.asarray(jnp.inf), "index": jnp.asarray(0)}
        return (z0, transformation.init(z0), jnp.asarray(1.0), jnp.asarray(1.0), best)

    def finish(carry, start_vector):
        # Start and returned gains are both judged by one plain evaluation of the real cost.
        best = carry[-1]
        best_vector = to_gains(best["z"])
        costs = jax.lax.map(real_cost, jnp.stack([start_vector, best_vector]))
        return best_vector, best["index"], costs

    return _Refinement(start, step, finish)


@functools.partial(jax.jit, static_argnames=("steps", "optimizer", "gradient"))
def _run(
    real_cost, surrogate_cost, bounds, settings, z0, start_vector, *, steps, optimizer, gradient
):
    """The whole refinement: ``steps + 1`` gradient evaluations and the two final costs.

    One module-level jitted function of the costs (pytrees, ``smcjax._tuning.cost``), the bounds,
    the learning rate and clip norm, and the start: a second ``refine`` of a scenario of the
    same structure, with other start gains, bounds, parameter values or learning rate, reuses
    its compiled program. ``steps`` (the history's length), the optimiser's kind and the
    gradient mode are structure.
    """
    run = _refinement(real_cost, surrogate_cost, bounds, settings, optimizer, gradient)
    # steps + 1 evaluations: the iterates before each step and the last one (whose own
    # update is never used).
    carry, (history, grad_norms) = jax.lax.scan(run.step, run.start(z0), jnp.arange(steps + 1))
    return (*run.finish(carry, start_vector), history, grad_norms)


@functools.partial(jax.jit, static_argnames=("optimizer", "gradient"))
def _first_carry(real_cost, surrogate_cost, bounds, settings, z0, *, optimizer, gradient):
    """The first carry of a refinement run in pieces."""
    return _refinement(real_cost, surrogate_cost, bounds, settings, optimizer, gradient).start(z0)


@functools.partial(jax.jit, static_argnames=("length", "optimizer", "gradient"))
def _run_piece(
    real_cost,
    surrogate_cost,
    bounds,
    settings,
    start_vector,
    carry,
    first,
    *,
    length,
    optimizer,
    gradient,
):
    """Iterates ``first .. first + length - 1`` from ``carry``, closed as if they were the last.

    The program is :func:`_run`'s (the same step on the same indices, its carry consumed by
    the same closing evaluation), so the pieces give the whole run's values bit for bit;
    ``(carry, history, grad_norms, closing)``, ``closing`` being what :func:`_run` returns
    first (the best gains so far, their iterate, the start's and their real costs).
    """
    run = _refinement(real_cost, surrogate_cost, bounds, settings, optimizer, gradient)
    carry, (history, grad_norms) = jax.lax.scan(run.step, carry, first + jnp.arange(length))
    return carry, history, grad_norms, run.finish(carry, start_vector)


def _compiled(function, arguments, statics, gradient):
    """``function`` lowered and compiled, refused (one line) if it will not fit in memory."""
    compiled = function.lower(*arguments, **statics).compile()
    check_compiled(
        compiled,
        f"refinement with the {gradient}-mode gradient",
        "use --gradient forward (memory independent of the horizon and the grid's "
        "residuals) or fewer [robust] variants"
        if gradient == "reverse"
        else "use fewer [robust] variants or a shorter horizon",
    )
    return compiled


def _run_whole(arguments, steps, optimizer, gradient, progress):
    """The refinement as one compiled call: ``(closing, history, grad_norms, run_s)``."""
    statics = dict(steps=steps, optimizer=optimizer, gradient=gradient)
    compiled = _compiled(_run, arguments, statics, gradient)
    begin = time.perf_counter()
    best_vector, best_step, costs, history, grad_norms = jax.block_until_ready(
        compiled(*arguments)
    )
    run_s = time.perf_counter() - begin
    if progress is not None:
        progress(steps + 1, steps + 1)
    return (best_vector, best_step, costs), history, grad_norms, run_s


def _run_in_pieces(arguments, steps, optimizer, gradient, progress):
    """The refinement as :func:`_run_piece` calls, ``progress(iterates, steps + 1)`` after
    each: the values of :func:`_run_whole`, bit for bit."""
    real_cost, surrogate_cost, bounds, settings, z0, start_vector = arguments
    costs_and_bounds = (real_cost, surrogate_cost, bounds, settings)
    statics = dict(optimizer=optimizer, gradient=gradient)
    carry = _first_carry(*costs_and_bounds, z0, **statics)
    programs, run_s, done, history, grad_norms = {}, 0.0, 0, [], []
    for length in piece_lengths(steps + 1, PROGRESS_PIECES):
        piece_arguments = (*costs_and_bounds, start_vector, carry, jnp.asarray(done))
        if length not in programs:
            programs[length] = _compiled(
                _run_piece, piece_arguments, {**statics, "length": length}, gradient
            )
        begin = time.perf_counter()
        carry, piece_history, piece_norms, closing = jax.block_until_ready(
            programs[length](*piece_arguments)
        )
        run_s += time.perf_counter() - begin
        history.append(piece_history)
        grad_norms.append(piece_norms)
        done += length
        progress(done, steps + 1)
    return closing, jnp.concatenate(history), jnp.concatenate(grad_norms), run_s


def refine(
    scenario_or_gains_doc,
    gains: dict | None = None,
    *,
    steps: int = 200,
    optimizer: str = "adam",
    lr: float | None = None,
    clip_norm: float = 1.0,
    gradient: str = "reverse",
    cost_fn=None,
    surrogate_fn=None,
    source: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> RefineResult:
    """Refine gains by gradient steps on the tuner's objective, inside the tuning bounds.

    Parameters
    ----------
    scenario_or_gains_doc : Scenario or dict
        A scenario with a ``[tuning]`` table, or a GAINS.json document (schema
        ``smcjax.gains/1``; its ``scenario`` carries the ``[tuning]`` table).
    gains : dict, optional
        Start gains (any subset; the rest from the document or scenario). Default: the
        document's or scenario's gains. The tuned ones must lie inside their bounds.
    steps : int
        Optimiser steps (each one gradient evaluation; L-BFGS adds its line search).
    optimizer : {"adam", "adamw", "nadam", "rmsprop", "sgd", "lbfgs"}
    lr : float, optional
        Learning rate in the unconstrained variables; default per optimiser
        (:data:`DEFAULT_LEARNING_RATES`; L-BFGS: none, the line search decides).
    clip_norm : float
        ``optax.clip_by_global_norm`` threshold on the gradient of cost / start cost.
    gradient : {"reverse", "forward"}
        How the derivative is computed (see the module docstring); same value either way.
    cost_fn : callable, optional
        ``f(vector) -> cost`` of the tuned gains (in ``[tuning]`` order) replacing the
        scenario's nominal cost, e.g. ``smcjax.robust_cost``; the returned gains never cost more
        than the start under it.
    surrogate_fn : callable, optional
        ``f(vector) -> cost`` whose gradient is followed. Default: the tanh surrogate for a
        sign-switching scenario without ``cost_fn``, else the cost itself (pass the robust
        cost of :func:`surrogate_scenario` here with a robust ``cost_fn`` and sign switching).
    source : str, optional
        The file the gains document was read from: errors name it, and a
        ``"module:attribute"`` plant or controller is looked up in its folder first.
    progress : callable, optional
        Called as ``progress(iterates_done, steps + 1)``. A long refinement (at least
        :data:`PROGRESS_MIN_WORK` iterates x rollout steps x rollouts) then runs in about
        :data:`PROGRESS_PIECES` compiled pieces, each continuing the last one's carry, with
        the same result bit for bit (:func:`_run_piece`); a shorter one, and L-BFGS (whose
        line search did not continue bit for bit), runs whole and reports once, at the end.

    Raises
    ------
    ConfigError
        Bad settings, a document of another schema, start gains outside their bounds or a
        start whose rollout diverges.
    """
    _check_settings(steps, optimizer, lr, clip_norm, gradient)
    scenario, document = _scenario_and_document(scenario_or_gains_doc, source)
    start = dict(scenario.controller.gains)
    start.update((document or {}).get("gains", {}))
    start.update(gains or {})
    unknown = sorted(set(start) - set(scenario.controller.gains))
    if unknown:
        raise ConfigError(
            f"gain {', '.join(map(repr, unknown))} is not a gain of controller "
            f"{scenario.controller.name!r}; valid: {', '.join(scenario.controller.gains)}"
        )
    scenario = scenario.replace(gains=start)
    start = dict(scenario.controller.gains)
    names, bounds = search_bounds(scenario)
    for name in names:
        lo, hi = scenario.tuning.bounds[name]
        if not lo <= start[name] <= hi:
            raise ConfigError(
                f"start gain {name} = {start[name]:g} lies outside its [tuning] bounds "
                f"[{lo:g}, {hi:g}]; refinement keeps the gains inside them"
            )
    lr = DEFAULT_LEARNING_RATES[optimizer] if lr is None else float(lr)

    real_cost = cost_fn or make_cost(scenario, names)
    surrogate = None
    if surrogate_fn is not None:
        surrogate = "custom"
    elif cost_fn is None and (smooth := surrogate_scenario(scenario)) is not None:
        surrogate_fn = make_cost(smooth, names)
        surrogate = {"switching": SURROGATE_SWITCHING, "boundary": scenario.controller.boundary}
    else:
        surrogate_fn = real_cost

    start_vector = jnp.asarray([start[n] for n in names])
    constrained = getattr(real_cost, "constrained", False)
    limits, t1 = scenario.tuning.constraints, scenario.simulation.t1
    start_report = None
    if constrained:
        # The gradient of the smooth penalty, every iterate judged by the rank key.
        start_objective, start_report = constrained_result(real_cost, start_vector, limits, t1)
        scale = start_objective if math.isfinite(start_objective) and start_objective > 0 else 1.0
        # A caller's own surrogate without constraints is followed as it is.
        if surrogate_fn is real_cost or getattr(surrogate_fn, "constrained", False):
            surrogate_fn = PenalisedCost(surrogate_fn, jnp.asarray(PENALTY_WEIGHT * scale))
    z_start = bounds.to_unconstrained(start_vector)
    # Plain functions become pytrees too (traced into a new program on every call).
    real_cost, surrogate_fn = (
        f if f is None or isinstance(f, eqx.Module) else jax.tree_util.Partial(f)
        for f in (real_cost, None if surrogate_fn is real_cost else surrogate_fn)
    )
    # The learning rate and the clip norm are data; the optimiser's kind is structure.
    settings = as_data({"lr": lr, "clip_norm": clip_norm})
    arguments = (real_cost, surrogate_fn, bounds, settings, z_start, start_vector)
    rollout_steps = round(scenario.simulation.t1 / scenario.simulation.dt)
    work = (steps + 1) * rollout_steps * int(getattr(real_cost, "rollouts", 1))
    in_pieces = progress is not None and optimizer != "lbfgs" and work >= PROGRESS_MIN_WORK
    run = _run_in_pieces if in_pieces else _run_whole
    with compile_events() as events:
        (best_vector, best_step, costs), history, grad_norms, run_s = run(
            arguments, steps, optimizer, gradient, progress
        )

    start_cost, final_cost = map(float, costs)
    if not math.isfinite(start_cost):
        raise ConfigError(
            "the start gains' rollout diverges (cost inf); refinement needs a finite start"
        )
    best_step = int(best_step)
    if best_step == 0 or not final_cost < start_cost:
        best_step, final_cost, best_vector = 0, start_cost, start_vector
    refined = dict(start)
    if best_step > 0:
        refined.update({n: float(v) for n, v in zip(names, np.asarray(best_vector), strict=True)})
    report = start_report
    if constrained:  # the objectives without the constraints, and the reports
        start_cost = start_objective
        final_cost, report = (
            constrained_result(real_cost, best_vector, limits, t1)
            if best_step > 0
            else (start_objective, start_report)
        )
    return RefineResult(
        scenario=scenario,
        names=names,
        start_gains=start,
        gains=refined,
        start_cost=start_cost,
        final_cost=final_cost,
        history=[float(v) for v in np.asarray(history)],
        grad_norm=float(grad_norms[best_step]),
        best_step=best_step,
        steps=steps,
        optimizer=optimizer,
        learning_rate=lr,
        clip_norm=clip_norm,
        gradient=gradient,
        surrogate=surrogate,
        timing={**events.summary(), "run_s": run_s},
        document=document,
        constraints=report,
        start_constraints=start_report,
    )
