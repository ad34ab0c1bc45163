"""The fit: the least-squares problem and :func:`identify` (docs/identify.md, "The fit").

The logged input is replayed open loop through the scenario's plant (``replay``), from the
first measured output, and the named ``[plant] params`` are adjusted to minimise the output
error, by Levenberg-Marquardt through the replay (``optimistix.LevenbergMarquardt``; the
Jacobian is forward-mode automatic differentiation of the whole rollout).

Initial state
    The display component that the output measures (``replay.observed_component``) starts at
    y_0 and is refined with the parameters; the others start at the scenario's x0, or are
    fitted (``fit_x0``).
Bounds
    Each fitted parameter stays in its box [lo, hi] (default [p/10, 10 p] around the start p)
    by the logistic map of :class:`smcjax.optim.Bounds` (``from_unconstrained``; c = log10 on
    the log-scale parameters), and the solver moves the unconstrained z. A start on a bound
    is moved 1e-6 of the box inside it (``Bounds.to_unconstrained``).
Optimum on a bound
    Where the data want a parameter beyond its box, the map sends z to infinity, where the
    cost's slope vanishes: Levenberg-Marquardt then stalls near the bound or runs out of
    steps. Each parameter that ends within :data:`BOUND_FRACTION` of its box (in search
    coordinates) from a bound is therefore held exactly on it and the others fitted again
    (the same compiled program: which parameters are held, and where, is data); it stays
    held if the first-order condition of a bound optimum holds there, the slope J^T r of the
    cost in it pointing out of the box, and is released otherwise. A held parameter is
    reported on its bound (``at_bound``, its standard error ``"at bound"``), not as a failed
    fit.
Insensitive parameters
    A parameter the output hardly depends on (a constant input at equilibrium leaves the
    tank's level independent of R) has a small column in J, which the scaled test of
    ``covariance`` cannot tell from any other; Levenberg-Marquardt wanders along it or walks
    it to a bound. Each parameter whose standard error exceeds :data:`INSENSITIVE_SCREEN`
    times its value is checked by its profile: it is held at its value multiplied and
    divided by :data:`INSENSITIVE_FACTOR` (inside its box) and the others are fitted again.
    If either raises the sum of squared residuals by less than :data:`INSENSITIVE_CHI2` times
    the residual variance s^2 (a factor 2 lies inside its one-standard-error region),
    the data do not determine it: it is held at its start, reported ``undetermined`` with
    that rise in units of s^2 (``insensitive``), and the others are fitted with it held.
    In the quadratic approximation the test is a relative standard error above 1/2.
Uncertainty and quality
    ``covariance`` (standard errors, undetermined parameters) and ``quality`` (the residuals
    against the noise, their whiteness).
"""

import math
import time
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.errors import ConfigError
from ..optim.bounds import Bounds
from .covariance import covariance
from .log import ExperimentLog, read_log
from .quality import assess_fit
from .replay import Schedule, make_schedule, observed_component, replay
from .result import IdentifyResult, fitted_document

#: A parameter this fraction of its box (search coordinates) from a bound is tried on it.
BOUND_FRACTION = 1e-3
#: The profile test of an insensitive parameter (module docstring).
INSENSITIVE_SCREEN = 0.1
INSENSITIVE_FACTOR = 2.0
INSENSITIVE_CHI2 = 1.0


class _Problem(eqx.Module):
    """The least-squares problem: unknowns theta = (fitted parameters, free x0 components).

    A parameter with ``held`` set is ``held_value`` whatever its z.
    """

    plant: eqx.Module
    params: tuple
    names: tuple = eqx.field(static=True)
    x0: jax.Array
    free_x0: tuple = eqx.field(static=True)
    bounds: Bounds
    held: jax.Array
    held_value: jax.Array
    schedule: Schedule
    y: jax.Array

    def to_theta(self, z):
        """Unconstrained z -> physical theta (parameters in their box, then free x0)."""
        n = len(self.names)
        p = jnp.where(self.held, self.held_value, self.bounds.from_unconstrained(z[:n]))
        return jnp.concatenate([p, z[n:]])

    def to_z(self, theta):
        n = len(self.names)
        return jnp.concatenate([self.bounds.to_unconstrained(theta[:n]), theta[n:]])

    def predict(self, theta):
        n = len(self.names)
        params = self.params._replace(**{name: theta[i] for i, name in enumerate(self.names)})
        x0 = self.x0
        for j, index in enumerate(self.free_x0):
            x0 = x0.at[index].set(theta[n + j])
        return replay(self.plant, params, x0, self.schedule)

    def residuals(self, theta):
        return self.predict(theta) - self.y


@eqx.filter_jit
def _solve(problem: _Problem, z0, rtol, atol, max_steps):
    """Levenberg-Marquardt from z0; the unknowns, residuals and Jacobian at its end."""
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    solution = optx.least_squares(
        lambda z, _: problem.residuals(problem.to_theta(z)),
        solver,
        z0,
        max_steps=max_steps,
        throw=False,
    )
    theta = problem.to_theta(solution.value)
    residuals = problem.residuals(theta)
    jacobian = jax.jacfwd(problem.residuals)(theta)
    converged = solution.result == optx.RESULTS.successful
    return solution.value, theta, residuals, jacobian, converged, solution.stats["num_steps"]


def _parse_names(fit) -> tuple:
    names = tuple(n.strip() for n in fit.split(",")) if isinstance(fit, str) else tuple(fit)
    if not names or any(not n for n in names):
        raise ConfigError("name at least one plant parameter to fit (e.g. --fit R,discharge)")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"parameter {', '.join(map(repr, repeated))} is named twice in fit")
    return names


def _check_bounds(names, start, bounds, log_scale):
    bounds = dict(bounds or {})
    unknown = sorted(set(bounds) - set(names))
    if unknown:
        raise ConfigError(
            f"bounds given for {', '.join(map(repr, unknown))}, which is not fitted; "
            f"fitted: {', '.join(names)}"
        )
    resolved = {}
    for name in names:
        p = start[name]
        if name in bounds:
            lo, hi = (float(v) for v in bounds[name])
        elif p > 0:
            lo, hi = p / 10.0, p * 10.0
        else:
            raise ConfigError(
                f"parameter {name} starts at {p:g}: the default bounds (positive, within a "
                f"factor 10 of the start) need a positive start; give --bounds {name}=LO:HI"
            )
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(f"bounds of {name}: need finite LO < HI, got {lo:g}:{hi:g}")
        if not lo <= p <= hi:
            raise ConfigError(f"{name} starts at {p:g}, outside its bounds {lo:g}:{hi:g}")
        if name in log_scale and lo <= 0:
            raise ConfigError(f"log scale for {name} needs a positive lower bound, got {lo:g}")
        resolved[name] = (lo, hi)
    return resolved


def _build_problem(scenario, log, fit, bounds, log_scale, fit_x0, columns):
    """Validate the request and set up the least-squares problem (see :func:`identify`)."""
    names = _parse_names(fit)
    plant = scenario.plant.plant()
    params = scenario.plant.parameters()
    fields = tuple(params._fields)
    unknown = [n for n in names if n not in fields]
    if unknown:
        raise ConfigError(
            f"unknown {plant.name} parameter {', '.join(map(repr, unknown))}; valid: "
            f"{', '.join(fields)}"
        )
    if isinstance(log_scale, bool):
        log_scale = names if log_scale else ()
    log_scale = tuple(log_scale)
    stray = [n for n in log_scale if n not in names]
    if stray:
        raise ConfigError(
            f"log scale asked for {', '.join(map(repr, stray))}, which is not fitted; "
            f"fitted: {', '.join(names)}"
        )
    start = {n: float(getattr(params, n)) for n in names}
    box = _check_bounds(names, start, bounds, log_scale)
    params = jax.tree.map(lambda v: jnp.asarray(v, dtype=float), params)
    x0 = np.asarray(scenario.simulation.x0, dtype=float)
    observed = observed_component(plant, params, x0)
    if observed is None and not fit_x0:
        raise ConfigError(
            f"the output of {plant.name} is not one of its states "
            f"({', '.join(plant.state_names)}), so the first sample does not give the initial "
            "state; use --fit-x0"
        )
    if not isinstance(log, ExperimentLog):
        time_column, input_column, output_column = columns
        log = read_log(
            log,
            time=time_column,
            input=input_column,
            output=output_column,
            output_state=None if observed is None else plant.state_names[observed],
        )
    # The measured component starts at y_0 and is refined with the parameters: a replay
    # pinned to the first (noisy) sample carries that sample's error for a whole time
    # constant, which biases the fit (docs/identify.md, "Initial state").
    free_x0 = tuple(i for i in range(x0.size) if fit_x0 or i == observed)
    unknowns = len(names) + len(free_x0)
    if len(log) <= unknowns:
        raise ConfigError(
            f"log {log.source!r} has {len(log)} samples, too few to fit {unknowns} unknowns "
            f"(the parameters and the initial state); it needs at least {unknowns + 1}"
        )
    lo_u, hi_u = (float(v) for v in plant.input_bounds(params))
    slack = 1e-9 * max([1.0] + [abs(v) for v in (lo_u, hi_u) if math.isfinite(v)])
    outside = int(np.count_nonzero((log.u < lo_u - slack) | (log.u > hi_u + slack)))
    if outside:
        raise ConfigError(
            f"log {log.source!r}: {outside} of {len(log)} input samples (column "
            f"{log.columns[1]!r}) lie outside {plant.name}'s input range [{lo_u:g}, {hi_u:g}]"
        )
    if observed is not None:
        x0[observed] = log.y[0]
    problem = _Problem(
        plant=plant,
        params=params,
        names=names,
        x0=jnp.asarray(x0),
        free_x0=free_x0,
        bounds=Bounds(
            [box[n][0] for n in names],
            [box[n][1] for n in names],
            [n in log_scale for n in names],
        ),
        held=jnp.zeros(len(names), dtype=bool),
        held_value=jnp.zeros(len(names)),
        schedule=make_schedule(log, float(scenario.simulation.dt)),
        y=jnp.asarray(log.y),
    )
    theta0 = jnp.asarray([start[n] for n in names] + [x0[i] for i in free_x0])
    return problem, problem.to_z(theta0), log, start, box, observed


#: Compiled fits kept for later calls in this process (most recent last), by structure.
_COMPILED: dict = {}
COMPILED_KEPT = 8


def _compiled_fit(problem: _Problem, z0, rtol, atol, max_steps):
    """``(program, compile_s)``: the compiled :func:`_solve` of this problem's structure (its
    plant, the names, the shapes; not the values), compiled once per process (compile_s 0
    after that; the persistent cache serves a later process)."""
    dynamic, static = eqx.partition((problem, z0), eqx.is_array)
    leaves, structure = jax.tree_util.tree_flatten(dynamic)
    static_leaves, static_structure = jax.tree_util.tree_flatten(static)
    key = (
        structure,
        static_structure,
        tuple(static_leaves),
        tuple((leaf.shape, str(leaf.dtype)) for leaf in leaves),
        (rtol, atol, max_steps),
    )
    try:
        program = _COMPILED.pop(key, None)
    except TypeError:  # an unhashable field of a user's plant: compile every time
        key, program = None, None
    compile_s = 0.0
    if program is None:
        begin = time.perf_counter()
        program = _solve.lower(problem, z0, rtol, atol, max_steps).compile()
        compile_s = time.perf_counter() - begin
    if key is not None:
        _COMPILED[key] = program
        while len(_COMPILED) > COMPILED_KEPT:
            _COMPILED.pop(next(iter(_COMPILED)))
    return program, compile_s


class _Solution(NamedTuple):
    """One solve: its problem (with what it held), the unconstrained and physical unknowns,
    the residuals and their Jacobian there, and whether and in how many steps it converged."""

    problem: _Problem
    z: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    jacobian: np.ndarray
    converged: bool
    steps: int

    @property
    def cost(self) -> float:
        return float(self.residuals @ self.residuals)

    @property
    def rmse(self) -> float:
        return math.sqrt(self.cost / self.residuals.size)


class _Solver:
    """The compiled fit, solved with some parameters held (``{index: value}``); ``stage``
    says what the solve is for, to the caller's ``progress``."""

    def __init__(self, problem, compiled, rtol, atol, max_steps, progress):
        self.problem, self.compiled = problem, compiled
        self.settings = (rtol, atol, max_steps)
        self.progress = progress
        self.iterations = 0

    def __call__(self, held: dict, z, stage: str) -> _Solution:
        if self.progress is not None:
            self.progress(stage)
        n = len(self.problem.names)
        mask, value = np.zeros(n, dtype=bool), np.zeros(n)
        for index, held_value in held.items():
            mask[index], value[index] = True, held_value
        problem = eqx.tree_at(
            lambda p: (p.held, p.held_value), self.problem, (jnp.asarray(mask), jnp.asarray(value))
        )
        found = jax.block_until_ready(self.compiled(problem, jnp.asarray(z), *self.settings))
        z, theta, residuals, jacobian, converged, steps = (np.asarray(v) for v in found)
        self.iterations += int(steps)
        return _Solution(problem, z, theta, residuals, jacobian, bool(converged), int(steps))


def _box_fraction(bounds: Bounds, values) -> np.ndarray:
    """Where ``values`` lie in their box, 0 (lower) to 1 (upper), in search coordinates."""
    width = bounds.search_upper - bounds.search_lower
    return np.asarray((bounds.to_search_space(values) - bounds.search_lower) / width)


def _on_bounds(bounds: Bounds, sides: dict) -> dict:
    """``{index: bound}`` of ``{index: -1 (lower) or +1 (upper)}``."""
    lower, upper = np.asarray(bounds.lower), np.asarray(bounds.upper)
    return {i: float(lower[i] if side < 0 else upper[i]) for i, side in sides.items()}


def _bound_holds(solution: _Solution, index: int, side: int) -> bool:
    """Whether a parameter held on a bound is a bound optimum to first order: the slope of
    the cost 0.5 |r|^2 in it, J^T r, does not point into the box."""
    slope = float(solution.jacobian[:, index] @ solution.residuals)
    return slope >= 0 if side < 0 else slope <= 0


def _hold_bounds(solve: _Solver, solution: _Solution) -> tuple[_Solution, dict]:
    """Hold the parameters whose optimum is on a bound there (module docstring); returns the
    solution and ``{index: -1 or +1}`` of those held."""
    bounds = solution.problem.bounds
    n = len(solution.problem.names)
    sides = {}
    for _ in range(n):
        fraction = _box_fraction(bounds, solution.theta[:n])
        near = {
            i: -1 if fraction[i] <= BOUND_FRACTION else 1
            for i in range(n)
            if i not in sides and min(fraction[i], 1.0 - fraction[i]) <= BOUND_FRACTION
        }
        if not near:
            break
        tried = {**sides, **near}
        names = solution.problem.names
        shown = ", ".join(names[i] for i in tried)
        trial = solve(
            _on_bounds(bounds, tried),
            solution.z,
            f"refitting with {shown} on a bound (rmse {solution.rmse:.6g} free)",
        )
        kept = {i: side for i, side in tried.items() if _bound_holds(trial, i, side)}
        if kept == sides:
            break  # no new bound holds the optimum: the solution stands
        if kept != tried:
            shown = ", ".join(names[i] for i in kept)
            trial = solve(_on_bounds(bounds, kept), solution.z, f"refitting with {shown} held")
        solution, sides = trial, kept
    return solution, sides


def _insensitive(solve: _Solver, solution: _Solution, sides: dict, labels) -> dict:
    """``{index: rise of the cost over s^2}`` of the parameters the data do not determine
    (module docstring, "Insensitive parameters")."""
    problem = solution.problem
    bounds, n = problem.bounds, len(problem.names)
    held = _on_bounds(bounds, sides)
    residuals, theta = solution.residuals, solution.theta
    variance = solution.cost / max(residuals.size - (theta.size - len(held)), 1)
    screen = covariance(solution.jacobian, residuals, labels).stderr
    lower, upper = np.asarray(bounds.lower), np.asarray(bounds.upper)
    found = {}
    for i in range(n):
        value, error = float(theta[i]), screen[labels[i]]
        if isinstance(error, str) or value == 0 or error <= INSENSITIVE_SCREEN * abs(value):
            continue
        rises = []
        for factor in (INSENSITIVE_FACTOR, 1.0 / INSENSITIVE_FACTOR):
            target = min(max(value * factor, lower[i]), upper[i])
            moved = _box_fraction(bounds, np.where(np.arange(n) == i, target, theta[:n]))[i]
            if abs(moved - _box_fraction(bounds, theta[:n])[i]) <= BOUND_FRACTION:
                continue  # no room on this side of the box
            stage = (
                f"profile of {labels[i]}: held at {target:.6g}, refitting (rmse "
                f"{solution.rmse:.6g} at {value:.6g})"
            )
            cost = solve({**held, i: target}, solution.z, stage).cost
            rises.append(cost - solution.cost if math.isfinite(cost) else math.inf)
        if rises and min(rises) < INSENSITIVE_CHI2 * variance:
            # Below 0 where a held fit beats an unconverged free one: as good as it, at least.
            found[i] = max(min(rises), 0.0) / variance
    return found


def identify(
    scenario,
    log,
    fit,
    *,
    bounds: dict | None = None,
    log_scale=False,
    fit_x0: bool = False,
    time_column: str | None = None,
    input_column: str | None = None,
    output_column: str | None = None,
    noise: float | None = None,
    max_steps: int = 200,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    progress: Callable[[str], None] | None = None,
) -> IdentifyResult:
    """Fit plant parameters of ``scenario`` to a logged run (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        Its plant, its ``[plant] params`` (the start), ``x0`` and ``dt``.
    log : ExperimentLog or str or Path
        The run (:func:`read_log` reads a path, with the column names below).
    fit : str or sequence of str
        The parameters to fit (``"R,discharge"`` or ``("R", "discharge")``).
    bounds : dict, optional
        ``{name: (lo, hi)}``; default ``(p/10, 10 p)`` around a positive start p.
    log_scale : bool or sequence of str
        Fit these parameters (all with True) in log coordinates.
    fit_x0 : bool
        Also fit the initial states that the output does not measure (else they start at
        the scenario's x0). The measured one is always refined from y_0.
    time_column, input_column, output_column : str, optional
        Column names of a CSV log that is neither a ``tank run`` log nor a ``simulate`` trace.
    noise : float, optional
        The output's noise level (standard deviation, output units) that the fit's residuals
        are judged against (``result.quality``); default: estimated from the residuals.
    max_steps : int
        Levenberg-Marquardt steps of each solve before it counts as not converged.
    rtol, atol : float
        The solver's convergence tolerances (on the unconstrained parameters and the cost).
    progress : callable, optional
        Called as ``progress(stage)`` as each stage of the fit begins (compiling, each solve,
        each profile of a parameter), ``stage`` a short phrase with what is known so far;
        the command line shows the current one every few seconds.

    Raises
    ------
    ConfigError
        Bad log (see :func:`read_log`), an unknown parameter, bad bounds or noise, fewer
        samples than unknowns, inputs outside the plant's input range, or a fit that does not
        converge (with no parameter on a bound to explain it).
    """
    if noise is not None and not (math.isfinite(noise) and noise > 0):
        raise ConfigError(f"the noise level must be a positive number, got {noise!r}")
    problem, z0, log, start, box, observed = _build_problem(
        scenario,
        log,
        fit,
        bounds,
        log_scale,
        fit_x0,
        (time_column, input_column, output_column),
    )
    names = problem.names
    n = len(names)
    if progress is not None:
        substeps = int(np.count_nonzero(np.asarray(problem.schedule.h)))
        progress(f"compiling the fit to {len(log)} samples ({substeps} RK4 substeps)")
    compiled, compile_s = _compiled_fit(problem, z0, rtol, atol, max_steps)
    state_names = problem.plant.state_names
    labels = names + tuple(f"x0.{state_names[i]}" for i in problem.free_x0)

    begin = time.perf_counter()
    solve = _Solver(problem, compiled, rtol, atol, max_steps, progress)
    solution = solve({}, z0, f"fitting {', '.join(names)} (Levenberg-Marquardt)")
    solution, sides = _hold_bounds(solve, solution)
    insensitive = _insensitive(solve, solution, sides, labels)
    if insensitive:
        sides = {i: side for i, side in sides.items() if i not in insensitive}
        held = _on_bounds(problem.bounds, sides)
        held.update({i: start[names[i]] for i in insensitive})
        shown = ", ".join(names[i] for i in insensitive)
        solution = solve(held, solution.z, f"refitting with {shown} held at the start")
    run_s = time.perf_counter() - begin

    residuals, theta = solution.residuals, solution.theta
    if not solution.converged or not np.all(np.isfinite(residuals)):
        raise ConfigError(
            f"the fit did not converge in {solution.steps} Levenberg-Marquardt steps (max "
            f"{max_steps}); nothing was written. Start nearer the data, narrow --bounds, or "
            "fit fewer parameters"
        )
    values = {label: float(v) for label, v in zip(labels, theta, strict=True)}
    at_bound = tuple(names[i] for i in sorted(sides))
    uncertainty = covariance(
        solution.jacobian,
        residuals,
        labels,
        fixed=at_bound,
        undetermined=[names[i] for i in insensitive],
    )
    initial = dict(zip(state_names, np.asarray(problem.x0, dtype=float).tolist(), strict=True))
    initial.update({label[3:]: values[label] for label in labels[n:]})
    # Without fit_x0 the refined measured initial state is a nuisance parameter: it is in
    # ``initial_state``, not among the reported parameters.
    shown = labels if fit_x0 else names
    starts = {**start, **{f"x0.{state_names[i]}": float(problem.x0[i]) for i in problem.free_x0}}
    fraction = _box_fraction(problem.bounds, theta[:n])
    near = {
        i: -1 if fraction[i] <= 0.5 else 1
        for i in range(n)
        if i not in sides and i not in insensitive
        if min(fraction[i], 1.0 - fraction[i]) <= BOUND_FRACTION
    }

    def named_sides(chosen):
        return {
            names[i]: ("lower", box[names[i]][0]) if side < 0 else ("upper", box[names[i]][1])
            for i, side in sorted(chosen.items())
        }

    from .._spec.schema import scenario_from_dict

    fitted_scenario = scenario_from_dict(
        fitted_document(scenario.to_dict(), {name: values[name] for name in names}),
        source=scenario.source,
    )
    return IdentifyResult(
        scenario=scenario,
        fitted_scenario=fitted_scenario,
        params={k: values[k] for k in shown},
        start={k: starts[k] for k in shown},
        stderr={k: uncertainty.stderr[k] for k in shown},
        correlation={a: {b: uncertainty.correlation[a][b] for b in shown} for a in shown},
        undetermined=tuple(k for k in uncertainty.undetermined if k in shown),
        at_bound=at_bound,
        initial_state=initial,
        rmse=float(np.sqrt(np.mean(residuals**2))),
        iterations=solve.iterations,
        log=log,
        predicted=residuals + log.y,
        bounds=box,
        insensitive={names[i]: float(rise) for i, rise in sorted(insensitive.items())},
        quality=assess_fit(residuals, log.y, named_sides(sides), named_sides(near), noise),
        timing={"compile_s": compile_s, "run_s": run_s},
    )
