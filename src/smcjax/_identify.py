"""Identification: fit a scenario's plant parameters to a logged run (docs/identify.md).

The logged input is replayed open loop through the scenario's plant, from the first measured
output, and the named ``[plant] params`` are adjusted to minimise the output error, by
Levenberg-Marquardt through the replay (``optimistix.LevenbergMarquardt``; the Jacobian is
forward-mode automatic differentiation of the whole rollout).

Replay
    Sample k of the log holds (t_k, u_k, y_k). The input is held from t_k to t_{k+1}
    (zero-order, as the rig applied it); each interval is integrated by classic RK4 in
    ceil((t_{k+1} - t_k) / dt) equal substeps, dt the scenario's step, so that samples need
    not lie on the dt grid. Only the plant interface is used (``to_state``, ``dynamics``,
    ``output``, ``input_bounds``, ``default_params``), so a user's plant works as a built-in
    one does. The scenario's disturbance is not replayed: whatever disturbed the run is in
    its log. A replay whose state becomes non-finite or exceeds 1e6 is frozen at its last
    finite state, so that a bad trial step of the solver is a large residual, not a NaN.
Initial state
    The display component that the output measures (found from the Jacobian of
    ``output(to_state(x))`` at the scenario's x0) starts at y_0; the others at the scenario's
    x0, or fitted (``fit_x0``).
Bounds
    Each fitted parameter stays in [lo, hi] (default [p/10, 10 p] around the start p) by the
    logistic map p = c^-1(c(lo) + (c(hi) - c(lo)) sigmoid(z)), c = log for the parameters on
    log scale and the identity otherwise; the solver moves the unconstrained z.
Uncertainty
    With r the N residuals and J = dr/dtheta in the physical parameters at the optimum, the
    covariance is s^2 (J^T J)^-1 with s^2 = |r|^2 / (N - P) (the Gauss-Newton approximation of
    the Hessian and the residual variance). J^T J is scaled to unit diagonal first; an
    eigenvalue below ``SINGULAR_TOLERANCE`` times the largest is a direction the data do not
    determine, and every parameter with a weight above ``UNDETERMINED_WEIGHT`` in it is
    reported as undetermined (no standard error, no correlation), the others from the
    pseudo-inverse.
"""

import csv
import dataclasses
import io
import math
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import _jax_setup  # noqa: F401  (float64 before any array)
from ._sim.solvers import rk4_step
from ._spec.errors import ConfigError
from ._spec.files import read_input, write_text
from ._spec.schema import parse_toml, read_text

SINGULAR_TOLERANCE = 1e-10
UNDETERMINED_WEIGHT = 0.01
DIVERGENCE_THRESHOLD = 1e6
#: The columns of the two logs smcjax writes: ``tank run`` and ``simulate``.
TANK_LOG_COLUMNS = ("t_actual_s", "u_cmd_cm3s", "level_cm")
TRACE_COLUMNS = ("t", "u")
UNDETERMINED = "undetermined"


# ------------------------------------------------------------------------------------ log
@dataclasses.dataclass(frozen=True)
class ExperimentLog:
    """A logged run: sample times, the input held from each sample, the measured output.

    Attributes
    ----------
    t, u, y : (N,) float arrays
        Strictly increasing times [s], the input applied from t_k to t_{k+1}, the output
        measured at t_k.
    columns : tuple of str
        The time, input and output column names read.
    kind : str
        ``"tank run"``, ``"simulate"`` or ``"columns"`` (named by the caller).
    source : str
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    columns: tuple
    kind: str
    source: str = "log"

    def __len__(self) -> int:
        return int(self.t.size)


def _observed_component(plant, params, x0_display) -> int | None:
    """The display component the output measures (None if the output is no single one).

    The slope of ``output(to_state(x))`` is a unit vector there. It is probed at x0 and, where
    it is not one there (at an empty tank the level's cube root has no finite slope), one
    unit away.
    """

    def measured(x):
        return plant.output(plant.to_state(x, params), params)

    x0 = jnp.asarray(x0_display, dtype=float)
    for point in (x0, x0 + 1.0):
        slope = np.asarray(jax.jacfwd(measured)(point))
        index = int(np.argmax(np.abs(np.nan_to_num(slope))))
        unit = np.zeros_like(slope)
        unit[index] = 1.0
        if np.allclose(slope, unit, rtol=0.0, atol=1e-9):
            return index
    return None


def read_log(path, *, time=None, input=None, output=None, output_state=None) -> ExperimentLog:
    """Read a logged run from a CSV file.

    Parameters
    ----------
    path : str or Path
        A ``smcjax tank run`` log (``t_actual_s``, ``u_cmd_cm3s``, ``level_cm``; a closing
        ``safe_stop`` row, which measures nothing, is dropped), a ``smcjax simulate`` trace
        (``t``, ``u`` and the state column ``output_state``), or any CSV with the columns
        named by ``time``, ``input`` and ``output``.
    time, input, output : str, optional
        Column names; each one given overrides the detected one.
    output_state : str, optional
        The state column of a ``simulate`` trace that the plant's output measures.

    Raises
    ------
    ConfigError
        Unreadable file, not a regular file (a FIFO or a device: refused before it is
        opened, since reading it could block), missing or non-numeric columns, NaN or
        infinite values (the line is named), time not strictly increasing, fewer than two
        samples.
    """
    source = str(path)
    try:
        rows = list(csv.reader(io.StringIO(read_input(path, "log").decode("utf-8"), newline="")))
    except OSError as err:
        raise ConfigError(f"cannot read log {source!r}: {err.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"log {source!r} is not a text CSV file") from None
    if not rows:
        raise ConfigError(f"log {source!r} is empty")
    header = [name.strip() for name in rows[0]]
    body = rows[1:]
    if all(name in header for name in TANK_LOG_COLUMNS):
        kind, detected = "tank run", TANK_LOG_COLUMNS
        if "status" in header and body:
            status = header.index("status")
            if len(body[-1]) > status and body[-1][status].strip() == "safe_stop":
                body = body[:-1]
    elif all(name in header for name in TRACE_COLUMNS) and output_state in header:
        kind, detected = "simulate", ("t", "u", output_state)
    else:
        kind, detected = "columns", (None, None, None)
    named = (time, input, output)
    columns = tuple(given or found for given, found in zip(named, detected, strict=True))
    if None in columns:
        missing = [
            opt
            for opt, col in zip(("--time", "--input", "--output"), columns, strict=True)
            if not col
        ]
        raise ConfigError(
            f"log {source!r} is neither a `tank run` log nor a `simulate` trace of this plant; "
            f"name its columns with {', '.join(missing)} (columns: {', '.join(header)})"
        )
    for option, column in zip(("time", "input", "output"), columns, strict=True):
        if column not in header:
            raise ConfigError(
                f"log {source!r} has no {option} column {column!r}; columns: {', '.join(header)}"
            )
    values = []
    for column in columns:
        index = header.index(column)
        series = np.empty(len(body))
        for row_number, row in enumerate(body):
            line = row_number + 2
            text = row[index].strip() if index < len(row) else ""
            try:
                value = float(text)
            except ValueError:
                raise ConfigError(
                    f"log {source!r} line {line}: column {column!r} is not a number: {text!r}"
                ) from None
            if not math.isfinite(value):
                raise ConfigError(
                    f"log {source!r} line {line}: column {column!r} is {text} (NaN or "
                    "infinite); cut the log to the rows that measured the plant"
                )
            series[row_number] = value
        values.append(series)
    t, u, y = values
    if t.size < 2:
        raise ConfigError(f"log {source!r} has {t.size} sample(s); a fit needs at least 2")
    steps = np.diff(t)
    if not np.all(steps > 0):
        line = int(np.argmax(~(steps > 0))) + 3
        raise ConfigError(
            f"log {source!r} line {line}: time {columns[0]!r} does not increase "
            f"({t[line - 3]:g} s then {t[line - 2]:g} s)"
        )
    return ExperimentLog(t=t, u=u, y=y, columns=columns, kind=kind, source=source)


# --------------------------------------------------------------------------------- replay
class Schedule(eqx.Module):
    """The replay's RK4 substeps (start time, length and held input of each) and, for each
    sample, the index of its output among the outputs after 0, 1, ..., S substeps."""

    t: jax.Array
    h: jax.Array
    u: jax.Array
    sample_index: jax.Array


#: The substeps are padded with empty ones (h = 0) to a multiple of this, so that logs of
#: about the same length share one compiled fit.
SCHEDULE_BLOCK = 512


def make_schedule(log: ExperimentLog, dt: float) -> Schedule:
    """Interval k (t_k to t_{k+1}, input u_k) in ceil((t_{k+1} - t_k)/dt) equal substeps."""
    gaps = np.diff(log.t)
    counts = np.maximum(1, np.ceil(gaps / dt - 1e-9).astype(int))
    h = np.repeat(gaps / counts, counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    starts = np.repeat(log.t[:-1], counts) + (np.arange(h.size) - first) * h
    u = np.repeat(log.u[:-1], counts)
    pad = -h.size % SCHEDULE_BLOCK
    return Schedule(
        t=jnp.asarray(np.concatenate([starts, np.full(pad, log.t[-1])])),
        h=jnp.asarray(np.concatenate([h, np.zeros(pad)])),
        u=jnp.asarray(np.concatenate([u, np.full(pad, log.u[-2])])),
        sample_index=jnp.asarray(np.concatenate([[0], np.cumsum(counts)])),
    )


def replay(plant, params, x0_display, schedule: Schedule) -> jax.Array:
    """The plant's output at every sample, the logged input held between samples (pure)."""
    params = plant.prepare(params)  # its derived coefficients once, outside the loop
    z0 = plant.to_state(x0_display, params)

    def body(carry, step):
        z, alive = carry
        t, h, u = step

        def field(tt, zz):
            return plant.dynamics(tt, zz, u, params)

        z_new = rk4_step(field, t, z, h, field(t, z), plant.keep_stages)
        ok = alive & jnp.all(jnp.isfinite(z_new)) & jnp.all(jnp.abs(z_new) < DIVERGENCE_THRESHOLD)
        z = jnp.where(ok, z_new, z)
        return (z, ok), plant.output(z, params)

    _, outputs = jax.lax.scan(body, (z0, jnp.asarray(True)), (schedule.t, schedule.h, schedule.u))
    outputs = jnp.concatenate([plant.output(z0, params)[None], outputs])
    return outputs[schedule.sample_index]


# ----------------------------------------------------------------------------------- fit
class _Problem(eqx.Module):
    """The least-squares problem: unknowns theta = (fitted parameters, free x0 components)."""

    plant: eqx.Module
    params: tuple
    names: tuple = eqx.field(static=True)
    x0: jax.Array
    free_x0: tuple = eqx.field(static=True)
    lower: jax.Array
    upper: jax.Array
    log_scale: tuple = eqx.field(static=True)
    schedule: Schedule
    y: jax.Array

    def _coordinate(self, p):
        scaled = jnp.asarray(self.log_scale)
        return jnp.where(scaled, jnp.log(jnp.where(scaled, p, 1.0)), p)

    def to_theta(self, z):
        """Unconstrained z -> physical theta (parameters in their bounds, then free x0)."""
        n = len(self.names)
        lo, hi = self._coordinate(self.lower), self._coordinate(self.upper)
        c = lo + (hi - lo) * jax.nn.sigmoid(z[:n])
        p = jnp.where(jnp.asarray(self.log_scale), jnp.exp(c), c)
        return jnp.concatenate([p, z[n:]])

    def to_z(self, theta):
        n = len(self.names)
        lo, hi = self._coordinate(self.lower), self._coordinate(self.upper)
        fraction = (self._coordinate(theta[:n]) - lo) / (hi - lo)
        return jnp.concatenate([jax.scipy.special.logit(fraction), theta[n:]])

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
    return theta, residuals, jacobian, converged, solution.stats["num_steps"]


def covariance(jacobian, residuals, names):
    """Standard errors, correlations and the undetermined parameters at the optimum.

    Returns ``(stderr, correlation, undetermined)``: ``stderr[name]`` a float or
    :data:`UNDETERMINED`, ``correlation[a][b]`` a float or None, ``undetermined`` a tuple.
    """
    jacobian = np.asarray(jacobian, dtype=float)
    residuals = np.asarray(residuals, dtype=float)
    n, p = jacobian.shape
    variance = float(residuals @ residuals) / (n - p)
    information = jacobian.T @ jacobian
    scale = np.sqrt(np.diag(information))
    undetermined = set(np.flatnonzero(~(scale > 0)).tolist())
    live = np.flatnonzero(scale > 0)
    cov_scaled = np.zeros((p, p))
    if live.size:
        scaled = information[np.ix_(live, live)] / np.outer(scale[live], scale[live])
        eigenvalues, vectors = np.linalg.eigh(scaled)
        null = eigenvalues < SINGULAR_TOLERANCE * eigenvalues.max()
        for direction in vectors[:, null].T:
            undetermined.update(live[np.abs(direction) > UNDETERMINED_WEIGHT].tolist())
        kept = ~null
        pinv = (vectors[:, kept] / eigenvalues[kept]) @ vectors[:, kept].T
        cov_scaled[np.ix_(live, live)] = pinv / np.outer(scale[live], scale[live])
    cov = variance * cov_scaled
    stderr, correlation = {}, {}
    for i, a in enumerate(names):
        stderr[a] = UNDETERMINED if i in undetermined else float(np.sqrt(cov[i, i]))
        correlation[a] = {}
        for j, b in enumerate(names):
            if i in undetermined or j in undetermined:
                correlation[a][b] = None
            else:
                correlation[a][b] = float(cov[i, j] / np.sqrt(cov[i, i] * cov[j, j]))
    return stderr, correlation, tuple(names[i] for i in sorted(undetermined))


@dataclasses.dataclass
class IdentifyResult:
    """What :func:`identify` found.

    Attributes
    ----------
    scenario : Scenario
        The input scenario.
    fitted_scenario : Scenario
        The input scenario with the fitted values in ``[plant] params`` (and no ``scale`` on
        them): ready for :func:`smcjax.tune`.
    params, start : dict
        Fitted and start values of the fitted parameters; with ``fit_x0``, also the fitted
        initial states, as ``"x0.<state>"``.
    stderr : dict
        Standard error of each, or ``"undetermined"``.
    correlation : dict of dict
        Correlation of each pair (None where one is undetermined).
    undetermined, at_bound : tuple of str
        Parameters the data do not determine; parameters that ended on a bound.
    initial_state : dict
        The replay's fitted initial state (display coordinates), every component.
    rmse : float
        Root-mean-square output error of the fitted replay over all samples.
    iterations : int
        Levenberg-Marquardt steps.
    log : ExperimentLog
    predicted : (N,) array
        The fitted replay's output at every sample.
    bounds : dict
        The ``(lo, hi)`` box of each fitted parameter.
    timing : dict
        ``compile_s`` and ``run_s`` of the fit.
    """

    scenario: object
    fitted_scenario: object
    params: dict
    start: dict
    stderr: dict
    correlation: dict
    undetermined: tuple
    at_bound: tuple
    initial_state: dict
    rmse: float
    iterations: int
    log: ExperimentLog
    predicted: np.ndarray
    bounds: dict
    timing: dict

    def to_json(self) -> dict:
        """``{"params", "stderr", "correlation", "rmse", "iterations"}``."""
        return {
            "params": dict(self.params),
            "stderr": dict(self.stderr),
            "correlation": {k: dict(v) for k, v in self.correlation.items()},
            "rmse": self.rmse,
            "iterations": self.iterations,
        }

    @property
    def plant_params(self) -> dict:
        """The fitted plant parameters (without fitted initial states)."""
        return {k: v for k, v in self.params.items() if not k.startswith("x0.")}

    def fitted_document(self, document: dict | None = None) -> dict:
        """The scenario document (a parsed TOML; default: the input scenario's source file)
        with the fitted values in ``[plant] params`` and no ``scale`` factor on them."""
        if document is None:
            document = _source_document(self.scenario)
        return fitted_document(document, self.plant_params)

    def write_toml(self, path, document: dict | None = None) -> Path:
        """Write the fitted scenario as TOML, atomically (a temporary file, then a rename)."""
        import tomli_w

        from ._sim.build import scenario_from_dict

        data = self.fitted_document(document)
        scenario_from_dict(data)  # what is written must load
        return write_text(path, tomli_w.dumps(data))


def _drop_none(value):
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def _source_document(scenario) -> dict:
    if scenario.source and Path(scenario.source).is_file():
        return parse_toml(read_text(scenario.source, "scenario"), scenario.source)
    return _drop_none(scenario.to_dict())


def fitted_document(document: dict, values: dict) -> dict:
    """A copy of a scenario document with ``values`` in ``[plant] params``, unscaled."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in document.items()}
    plant = data.setdefault("plant", {})
    plant["params"] = {**plant.get("params", {}), **{k: float(v) for k, v in values.items()}}
    scale = {k: v for k, v in plant.get("scale", {}).items() if k not in values}
    if scale:
        plant["scale"] = scale
    else:
        plant.pop("scale", None)
    return data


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


_EDGE = 1e-6  # a start on a bound is moved this fraction of the box inside it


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
    observed = _observed_component(plant, params, x0)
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
        lower=jnp.asarray([box[n][0] for n in names]),
        upper=jnp.asarray([box[n][1] for n in names]),
        log_scale=tuple(n in log_scale for n in names),
        schedule=make_schedule(log, float(scenario.simulation.dt)),
        y=jnp.asarray(log.y),
    )
    inside = []
    for n in names:
        lo, hi = box[n]
        edge = _EDGE * (hi - lo)
        inside.append(min(max(start[n], lo + edge), hi - edge))
    theta0 = jnp.asarray(inside + [x0[i] for i in free_x0])
    return problem, problem.to_z(theta0), log, start, box, observed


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
    max_steps: int = 200,
    rtol: float = 1e-8,
    atol: float = 1e-10,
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
    max_steps : int
        Levenberg-Marquardt steps before the fit counts as not converged.
    rtol, atol : float
        The solver's convergence tolerances (on the unconstrained parameters and the cost).

    Raises
    ------
    ConfigError
        Bad log (see :func:`read_log`), an unknown parameter, bad bounds, fewer samples than
        unknowns, inputs outside the plant's input range, or a fit that does not converge.
    """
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
    begin = time.perf_counter()
    compiled = _solve.lower(problem, z0, rtol, atol, max_steps).compile()
    compile_s = time.perf_counter() - begin
    begin = time.perf_counter()
    theta, residuals, jacobian, converged, steps = jax.block_until_ready(
        compiled(problem, z0, rtol, atol, max_steps)
    )
    run_s = time.perf_counter() - begin

    theta = np.asarray(theta)
    residuals = np.asarray(residuals)
    steps = int(steps)
    if not bool(converged) or not np.all(np.isfinite(residuals)):
        raise ConfigError(
            f"the fit did not converge in {steps} Levenberg-Marquardt steps (max {max_steps}); "
            "nothing was written. Start nearer the data, narrow --bounds, or fit fewer "
            "parameters"
        )
    state_names = problem.plant.state_names
    labels = names + tuple(f"x0.{state_names[i]}" for i in problem.free_x0)
    stderr, correlation, undetermined = covariance(jacobian, residuals, labels)
    values = {label: float(v) for label, v in zip(labels, theta, strict=True)}
    initial = dict(zip(state_names, np.asarray(problem.x0, dtype=float).tolist(), strict=True))
    initial.update({label[3:]: values[label] for label in labels[len(names) :]})
    # Without fit_x0 the refined measured initial state is a nuisance parameter: it is in
    # ``initial_state``, not among the reported parameters.
    shown = labels if fit_x0 else names
    at_bound = tuple(
        n
        for n in names
        if min(values[n] - box[n][0], box[n][1] - values[n]) <= 1e-6 * (box[n][1] - box[n][0])
    )
    starts = {**start, **{f"x0.{state_names[i]}": float(problem.x0[i]) for i in problem.free_x0}}

    from ._sim.build import scenario_from_dict

    fitted_scenario = scenario_from_dict(
        fitted_document(scenario.to_dict(), {n: values[n] for n in names}),
        source=scenario.source,
    )
    return IdentifyResult(
        scenario=scenario,
        fitted_scenario=fitted_scenario,
        params={k: values[k] for k in shown},
        start={k: starts[k] for k in shown},
        stderr={k: stderr[k] for k in shown},
        correlation={a: {b: correlation[a][b] for b in shown} for a in shown},
        undetermined=tuple(k for k in undetermined if k in shown),
        at_bound=at_bound,
        initial_state=initial,
        rmse=float(np.sqrt(np.mean(residuals**2))),
        iterations=steps,
        log=log,
        predicted=residuals + log.y,
        bounds=box,
        timing={"compile_s": compile_s, "run_s": run_s},
    )


def plot_identification(result: IdentifyResult, path=None, *, title=None):
    """Measured and fitted output, the residual and the input over time; PNG at ``path``."""
    from .plot import _save, plt

    log = result.log
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(log.t, log.y, ".", ms=2, color="0.5", label=f"measured ({log.columns[2]})")
    axes[0].plot(log.t, result.predicted, lw=1.2, label="fitted replay")
    axes[0].set_ylabel("output")
    axes[1].plot(log.t, log.y - result.predicted, lw=0.8)
    axes[1].set_ylabel("measured - fitted")
    axes[2].step(log.t, log.u, where="post", lw=0.8)
    axes[2].set_ylabel(f"input ({log.columns[1]})")
    axes[2].set_xlabel(f"time [s] ({log.columns[0]})")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    text = ", ".join(
        f"{n} = {v:.5g}"
        + ("" if result.stderr[n] == UNDETERMINED else f" +- {result.stderr[n]:.2g}")
        for n, v in result.params.items()
    )
    fig.suptitle(f"{title + ': ' if title else ''}{text}; RMSE {result.rmse:.3g}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
