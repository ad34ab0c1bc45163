"""The machinery every reproduction case shares: scenarios, closed loops, tuning, measures.

Three choices keep ``smcjax reproduce`` honest and fast:

- **The controller's model stays nominal.** :func:`closed_loop` fixes the loop's
  ``ClosedLoop.model`` at the nominal parameters, whatever the true ones, so a +-10 %
  variation of the true plant is a model mismatch the law must reject (the laws are
  model-based: a controller that knew the varied parameters would follow its reaching law
  exactly whatever they are).
- **Numbers are traced, not compiled in.** :func:`closed_loop` turns every float setting of
  the system (actuator limit, disturbance size, boundary layer, ...) into an array, so runs
  that differ only in such numbers share one compiled rollout.
- **One program per loop.** :class:`Batch` runs a loop's rollouts in fixed-size batches
  (the swarm size), so tuning (:func:`tune_seeds`, the search of :func:`smcjax.tune`), the
  table and figure runs, the sweeps and the robustness corners share one compiled program.
  Compilation, not integration, dominates a short run on a CPU.
"""

import dataclasses
import itertools
import math
from importlib import resources
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._sim.build import build_closed_loop
from .._sim.metrics import METRIC_NAMES
from .._sim.simulate import rollout
from .._spec.errors import ConfigError
from .._spec.schema import load_scenario, scenario_from_dict
from .._tuning.cost import objective_value
from .._tuning.tune import HostSteps, make_optimizer, search_bounds, swarm_search, tuned_gains

# The reproduction scenarios: the examples shipped with the package. In a checkout
# src/smcjax/examples is a link to the repository's examples/, which the wheel's build copies
# in (package data), so an installed smcjax finds the same files.
DEFAULT_SCENARIO_FOLDER = Path(str(resources.files("smcjax") / "examples"))

# The physical parameters varied by +-10 % in the robustness study, per plant. For the tank
# the controller measures the true level and reads it through its nominal geometry
# (ConicalTank.observed_state), so R and H are a model mismatch like the others.
VARIED_PARAMETERS = {
    "inverted_pendulum": ("M", "m", "I", "l"),
    "cart_pole": ("M", "m", "I", "l"),
    "van_der_pol": ("a", "mu", "b"),
    "conical_tank": ("R", "H", "discharge", "F_in_max"),
}

# Every metric the rollout computes but the two error integrals the thesis's tables never
# print, and whether the run diverged.
METRICS_REPORTED = (*(m for m in METRIC_NAMES if m not in ("iae", "itae")), "diverged")


@dataclasses.dataclass(frozen=True)
class Settings:
    """Sizes of one reproduction run.

    Attributes
    ----------
    quick : bool
        Small swarms and few seeds (the test suite's run); the full run uses the thesis's
        swarm (50 particles, 5 subpopulations, 90 iterations).
    particles, subswarms, iterations : int
        Swarm of every MPSO tuning.
    convergence_seeds : int
        Seeds of the MPSO-vs-PSO convergence study.
    all_corners : bool
        Robustness over all 2^n corners of the +-10 % box (full) or only the all-low and
        all-high corners (quick).
    """

    quick: bool
    particles: int
    subswarms: int
    iterations: int
    convergence_seeds: int
    all_corners: bool

    @classmethod
    def for_run(cls, quick: bool) -> "Settings":
        if quick:
            return cls(True, 8, 2, 4, 3, False)
        return cls(False, 50, 5, 90, 10, True)


# --- scenarios -----------------------------------------------------------------------------
def load_case_scenario(folder: Path, name: str):
    """Load ``folder/name``; the scenario's ``source`` is the repository-relative path."""
    path = Path(folder) / name
    if not path.exists():
        raise ConfigError(
            f"reproduction scenario {name!r} not found in {str(folder)!r}; pass the folder "
            "that holds it with --scenarios"
        )
    scenario = load_scenario(path)
    return dataclasses.replace(scenario, source=f"examples/{name}")


def variant(scenario, controller: dict, bounds: dict | None = None):
    """The scenario with another controller (a [controller] table: ``name``, ``gains`` and
    any settings to change) and, if given, other tuning bounds.

    The objective and weights of the scenario's [tuning] table are kept; with ``bounds``
    every bounded gain is searched on a log scale, without them the scenario's [tuning]
    stays as it is.
    """
    data = scenario.to_dict()
    data["controller"] = {**data["controller"], **controller}
    if controller["name"] != "pi_2smc_pd":
        data["controller"].pop("blend", None)
    data["controller"]["gains"] = dict(controller["gains"])
    if bounds is not None:
        tuning = data.get("tuning", {"objective": "ise", "weights": {}})
        data["tuning"] = {**tuning, "bounds": bounds, "log_scale": list(bounds)}
    return dataclasses.replace(scenario_from_dict(data), source=scenario.source)


# --- closed loops --------------------------------------------------------------------------
def _as_array(value):
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value
    return jnp.asarray(value, dtype=float)


def closed_loop(scenario):
    """``(system, nominal_params, x0, config)``: the scenario's closed loop, model pinned to
    the nominal parameters, every float setting an array (traced, not compiled in)."""
    system, params, x0, config = build_closed_loop(scenario, nominal_model=True)
    return jax.tree.map(_as_array, system), params, x0, config


def with_settings(system, **values):
    """The system with some of its traced numbers replaced: ``u_limit``, and the fields of its
    parts as ``<part>_<field>`` (``disturbance_area``, ``reference_value``,
    ``controller_blend``, ...)."""
    for key, value in values.items():
        part, _, field = key.partition("_")
        if part in ("disturbance", "reference", "controller"):
            system = eqx.tree_at(
                lambda s, p=part, f=field: getattr(getattr(s, p), f), system, _as_array(value)
            )
        else:
            system = eqx.tree_at(lambda s, k=key: getattr(s, k), system, _as_array(value))
    return system


@dataclasses.dataclass
class Run:
    """One simulated closed loop, its trace as NumPy arrays and its metrics."""

    gains: dict
    ts: np.ndarray
    states: np.ndarray
    u: np.ndarray
    e: np.ndarray
    s: np.ndarray
    reference: np.ndarray
    metrics: dict
    state_names: tuple
    cost: float

    def state(self, name: str) -> np.ndarray:
        return self.states[:, self.state_names.index(name)]

    @property
    def output(self) -> np.ndarray:
        return self.reference - self.e


@dataclasses.dataclass(frozen=True)
class Request:
    """One rollout of a batch: gains, and optionally the true plant's parameters and x0."""

    gains: dict
    params: object = None
    x0: tuple | None = None


@eqx.filter_jit
def _rollout_batch(system, gains, params, x0, config):
    """``rollout`` vmapped over (gains, parameters, x0), traces kept."""
    return jax.vmap(lambda g, p, x: rollout(system, g, p, x, config))(gains, params, x0)


def _stack(trees):
    return jax.tree.map(lambda *leaves: jnp.stack([jnp.asarray(v, float) for v in leaves]), *trees)


class Batch:
    """Rollouts of one closed loop in batches of a fixed size.

    One compiled program per loop structure serves everything the report asks of the loop:
    the swarm's costs while tuning, the runs behind the tables and figures, the sweeps and the
    robustness corners (a request list is cut into batches, the last one padded).

    Parameters
    ----------
    scenario : Scenario
        The loop's scenario (its [tuning] objective and weights give the cost).
    system, params, x0, config
        From :func:`closed_loop`; ``params`` are the nominal (and default true) parameters.
    size : int
        Rollouts per batch: the swarm size, so that tuning uses the same program.
    """

    def __init__(self, scenario, system, params, x0, config, size: int):
        self.scenario, self.system, self.config, self.size = scenario, system, config, size
        self.params = jax.tree.map(lambda v: jnp.asarray(v, float), params)
        self.x0 = tuple(x0)

    def _solve(self, system, requests):
        gains = _stack([r.gains for r in requests])
        params = _stack([self.params if r.params is None else r.params for r in requests])
        x0 = jnp.asarray([self.x0 if r.x0 is None else r.x0 for r in requests], dtype=float)
        return _rollout_batch(system, gains, params, x0, self.config)

    def runs(self, requests, system=None) -> list:
        """The :class:`Run` of each request, on ``system`` (default: the loop's own)."""
        system = self.system if system is None else system
        tuning = self.scenario.tuning
        out = []
        for start in range(0, len(requests), self.size):
            chunk = list(requests[start : start + self.size])
            padded = chunk + [chunk[-1]] * (self.size - len(chunk))
            solution = self._solve(system, padded)
            costs = np.asarray(
                objective_value(solution.metrics, tuning.objective, tuning.weights, self.config.t1)
            )
            host = jax.tree.map(np.asarray, solution)
            for i, request in enumerate(chunk):
                metrics = {
                    name: float(host.metrics[name][i])
                    for name in (*METRICS_REPORTED, "divergence_time")
                }
                metrics["diverged"] = bool(metrics["diverged"])
                metrics["near_singular_steps"] = int(metrics["near_singular_steps"])
                out.append(
                    Run(
                        gains={k: float(v) for k, v in request.gains.items()},
                        ts=host.ts[i],
                        states=host.states[i],
                        u=host.u[i],
                        e=host.e[i],
                        s=host.s[i],
                        reference=host.reference[i],
                        metrics=metrics,
                        state_names=tuple(system.plant.state_names),
                        cost=float(costs[i]),
                    )
                )
        return out

    def run(self, gains, system=None, **request) -> Run:
        """One run (a batch of one request, padded)."""
        return self.runs([Request(gains, **request)], system)[0]

    def costs(self, positions, names) -> jax.Array:
        """The tuning cost of each row of ``positions`` (``size`` rows of the ``names``
        gains, the others fixed at the scenario's), the objective of ``make_cost``."""
        fixed = dict(self.scenario.controller.gains)
        gains = {name: jnp.full((self.size,), value, dtype=float) for name, value in fixed.items()}
        gains.update({name: positions[:, i] for i, name in enumerate(names)})
        params = jax.tree.map(lambda v: jnp.broadcast_to(v, (self.size,)), self.params)
        x0 = jnp.broadcast_to(jnp.asarray(self.x0, dtype=float), (self.size, len(self.x0)))
        solution = _rollout_batch(self.system, gains, params, x0, self.config)
        tuning = self.scenario.tuning
        return objective_value(solution.metrics, tuning.objective, tuning.weights, self.config.t1)


# --- tuning --------------------------------------------------------------------------------
@dataclasses.dataclass
class TuningRuns:
    """Tuning of one scenario for several seeds.

    Attributes
    ----------
    names : tuple of str
        The tuned gains (the scenario's [tuning] bounds).
    gains : list of dict
        All gains per seed (tuned and fixed).
    best_cost : (S,) array
        Best swarm cost per seed.
    history : (S, iterations) array
        Best cost after each iteration, per seed.
    """

    algorithm: str
    seeds: tuple
    names: tuple
    gains: list
    best_cost: np.ndarray
    history: np.ndarray


def tune_seeds(batch: Batch, settings: Settings, *, algorithm="mpso", seeds=(0,)) -> TuningRuns:
    """Tune the loop's [tuning] gains once per seed, the swarm evaluated by ``batch``.

    Each seed runs :func:`smcjax.tune`'s loop (``swarm_search``) on the search of
    ``smcjax.tune(scenario, algorithm=algorithm, particles=..., subswarms=...,
    iterations=..., seed=seed)``: the optimiser of ``make_optimizer``, the box of
    ``search_bounds`` and the seed's keys. Its steps are ``HostSteps``: the swarm's costs
    come from the loop's batched program instead of a separate one, so tuning compiles
    nothing new.
    """
    names, bounds = search_bounds(batch.scenario)
    optimizer = make_optimizer(
        algorithm, bounds, settings.particles, settings.subswarms, settings.iterations
    )
    gains, best_cost, histories = [], [], []
    for seed in seeds:
        stepper = HostSteps(optimizer, lambda positions: batch.costs(positions, names), seed)
        state, history, _ = swarm_search(stepper, settings.iterations, settings.iterations)
        gains.append(tuned_gains(batch.scenario, names, state.best_position))
        best_cost.append(float(state.best_fitness))
        histories.append(np.asarray(history, dtype=float))
    return TuningRuns(
        algorithm=algorithm,
        seeds=tuple(int(s) for s in seeds),
        names=tuple(names),
        gains=gains,
        best_cost=np.asarray(best_cost),
        history=np.stack(histories),
    )


# --- parameter variation -------------------------------------------------------------------
def variation_corners(plant_name: str, all_corners: bool, spread: float = 0.1) -> list:
    """Scale dicts of the +-``spread`` box of :data:`VARIED_PARAMETERS`.

    All 2^n corners, or only the all-low and all-high ones.
    """
    names = VARIED_PARAMETERS[plant_name]
    factors = (1.0 - spread, 1.0 + spread)
    if all_corners:
        return [
            dict(zip(names, c, strict=True)) for c in itertools.product(factors, repeat=len(names))
        ]
    return [dict.fromkeys(names, f) for f in factors]


# --- measures from a trace -----------------------------------------------------------------
def window_settling_time(run: Run, start: float, end: float, band: float, scale: float):
    """First time in [start, end) after which |e| <= band * scale until ``end``.

    Measured from ``start``; NaN if |e| is outside the band at the end of the window.
    """
    inside = (run.ts >= start - 1e-12) & (run.ts < end - 1e-12)
    ts, err = run.ts[inside], np.abs(run.e[inside])
    outside = err > band * scale
    if not outside.any():
        return 0.0
    if outside[-1]:
        return math.nan
    last = np.flatnonzero(outside)[-1]
    return float(ts[last + 1] - start)


def window_overshoot(run: Run, start: float, end: float, y0: float, y_final: float) -> float:
    """Largest excursion of y beyond ``y_final`` in the direction of travel, in [start, end)."""
    inside = (run.ts >= start - 1e-12) & (run.ts < end - 1e-12)
    direction = 1.0 if y_final >= y0 else -1.0
    return float(max(0.0, np.max(direction * (run.output[inside] - y_final))))


def max_abs_error(run: Run, start: float) -> float:
    """max |e| from ``start`` on (a disturbance's peak effect, or the tracking error)."""
    return float(np.max(np.abs(run.e[run.ts >= start - 1e-12])))


@eqx.filter_jit
def _input_gains(plant, model, states):
    """G of the controller's model ``model`` along a trace of display states."""

    def gain(display):
        return plant.affine_terms(plant.to_state(display, model), model)[1]

    return jax.vmap(gain)(states)


def singular_crossing(run: Run, system, u_limit: float) -> dict:
    """How the trajectory met G = 0 (the "singularity" of Table 4.1), measured.

    Returns ``near_singular_steps`` and ``min_abs_g`` (from the rollout's metrics),
    ``crossings`` (sign changes of G along the trajectory: each one passes G = 0 exactly,
    between grid points or not) and ``u_at_limit`` (whether |u| was at the actuator limit at
    a grid point with |G| < g_min), and ``max_abs_u_near`` (max |u| there; NaN if none).
    """
    plant = system.plant
    # The loops of the reproduction pin the model at the nominal parameters (closed_loop).
    model = system.model_params(None)
    g = np.asarray(_input_gains(plant, model, jnp.asarray(run.states)))
    threshold = float(plant.singularity_threshold(model))
    near = np.abs(g) < threshold
    finite = np.isfinite(g)
    signs = np.sign(g[finite])
    crossings = int(np.count_nonzero(signs[1:] * signs[:-1] < 0))
    near_u = np.abs(run.u[near])
    return {
        "near_singular_steps": run.metrics["near_singular_steps"],
        "min_abs_g": run.metrics["min_abs_g"],
        "crossings": crossings,
        "u_at_limit": bool(near.any() and np.any(near_u >= u_limit * (1 - 1e-9))),
        "max_abs_u_near": float(near_u.max()) if near.any() else math.nan,
        "g_min": threshold,
    }
