"""``smcjax.chattering_sweep``: the chattering over a grid of actuator lags and sample times,
simulated in one compiled call and predicted beside it (docs/derivations.md, "Chattering
prediction").

Every grid point is the scenario's closed loop with another lag and another sample time. The
lag is data of the actuator (``Actuator.lag``) and the sample time a number of rollout steps
m, so that one ``jax.vmap`` runs the whole grid: each step either advances the continuous
loop (m = 0: the control inside the solver's stages, as :func:`smcjax.simulate`'s
continuous mode) or the held one (m > 0: the command computed at every m-th step and held,
the controller's state updated at the samples by its forward Euler; sampled mode's
arithmetic, with the hold selected step by step where sampled mode scans the samples).
"""

import dataclasses
import functools
import math

import numpy as np

from .._spec.errors import ConfigError
from .._spec.schema import Scenario
from .._spec.schema.actuator import LAG_STEPS_MIN
from .._spec.schema.scenario import FUSED_SOLVERS
from .loops import switching_loop
from .measure import measure
from .predict import Cause, input_gain, predict, steady_start

# The largest grid x steps one sweep holds (its traces of s and u: 160 MB at this size).
MAX_GRID_STEPS = 10_000_000
# The largest |z| a grid point's rollout may reach before it counts as diverged
# (SimulationConfig's default).
DIVERGENCE = 1e6


@dataclasses.dataclass(frozen=True)
class ChatteringSweep:
    """:func:`chattering_sweep`'s result: on the grid ``lags`` x ``sample_times``
    (``sample_times`` 0: continuous), each of ``predicted`` and ``simulated`` maps
    ``frequency`` [rad/s], ``amplitude_s`` and ``amplitude_u`` to an (L, S) array, NaN where
    the point has no cycle (predicted) or none was measured (simulated)."""

    law: str
    switching: str
    lags: np.ndarray
    sample_times: np.ndarray
    predicted: dict
    simulated: dict
    start: float

    def to_dict(self) -> dict:
        def table(values):
            return {name: np.asarray(grid).tolist() for name, grid in values.items()}

        return {
            "law": self.law,
            "switching": self.switching,
            "lags": self.lags.tolist(),
            "sample_times": self.sample_times.tolist(),
            "predicted": table(self.predicted),
            "simulated": table(self.simulated),
            "start": self.start,
        }


def _values(values, what: str) -> list:
    if isinstance(values, int | float):
        values = [values]
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a list of numbers, got {str(values)[:80]!r}") from None
    if not out:
        raise ConfigError(f"{what} must name at least one value")
    bad = [v for v in out if not math.isfinite(v)]
    if bad:
        raise ConfigError(f"{what} must be finite numbers of seconds, got {bad[0]}")
    return out


def check_grid(scenario: Scenario, lags, sample_times) -> tuple:
    """``(lags, substeps)``: the lags [s] and each sample time as a whole number of rollout
    steps (0: continuous), checked; :class:`ConfigError` naming the first bad value."""
    dt = scenario.simulation.dt
    lags = _values(lags, "the sweep's lags")
    for lag in lags:
        if not lag >= LAG_STEPS_MIN * dt:
            raise ConfigError(
                f"the sweep's lag {lag:g} s is below {LAG_STEPS_MIN:g} dt = "
                f"{LAG_STEPS_MIN * dt:g} s, where the fixed-step solvers turn unstable; "
                "raise it or lower simulation.dt"
            )
    substeps = []
    for T in _values(sample_times, "the sweep's sample times"):
        ratio = T / dt
        if T != 0 and (T < 0 or abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1):
            raise ConfigError(
                f"the sweep's sample time {T:g} s must be 0 (continuous) or a whole multiple "
                f"of dt = {dt:g} s"
            )
        substeps.append(int(round(ratio)))
    steps = round(scenario.simulation.t1 / dt)
    if len(lags) * len(substeps) * steps > MAX_GRID_STEPS:
        raise ConfigError(
            f"the sweep's {len(lags)} x {len(substeps)} grid of {steps:,} steps each is more "
            f"than {MAX_GRID_STEPS:,} steps; take fewer points or a shorter t1"
        )
    return lags, substeps


def check_sweep_scenario(scenario: Scenario) -> None:
    """Refuse what the sweep's rollout does not run: a sensor, an estimator, a solver
    that is not fused."""
    if scenario.sensor is not None or scenario.estimator is not None:
        raise ConfigError(
            "the sweep runs the law on the exact state: remove [sensor] and [estimator]"
        )
    solver = scenario.simulation.solver
    if solver not in FUSED_SOLVERS:
        raise ConfigError(
            f"the sweep steps with solver {', '.join(FUSED_SOLVERS)}; got {solver!r}: set "
            "[simulation] solver to one of them"
        )


def _rollouts(system, gains, params, x0, lags, substeps, *, dt, steps, solver, modes, first):
    """The grid's traces of s and u (G, steps) and the mean display state from step ``first``
    on (G, n): one vmapped scan (see the module)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from .._sim.solvers import fused_step

    plant = system.plant
    params = plant.prepare(params)
    if system.model is not None:
        system = eqx.tree_at(lambda s: s.model, system, plant.prepare(system.model))
    x_start = plant.to_state(x0, params)
    n_plant = system.layout.plant_size
    keep = plant.keep_stages

    def one(lag, m):
        loop = eqx.tree_at(lambda s: s.actuator.lag, system, lag)
        z0 = loop.initial_state(x_start, params)
        sampled = m > 0
        period = m * dt

        def field(t, z):
            return loop.vector_field(t, z, gains, params)

        def body(carry, n):
            z, held, pending, alive, total = carry
            t = n * dt
            at_sample = sampled & (n % jnp.maximum(m, 1) == 0)
            if "sampled" in modes:
                # The update of the last sample's controller state, due at this one.
                updated = loop.sample_update(z, pending, period, alive, gains)
                z = jnp.where(at_sample & (n > 0), updated, z)
            control = loop.control(t, z, gains, params)
            held = jnp.where(at_sample, control.u, held)
            pending = jax.tree.map(lambda a, b: jnp.where(at_sample, a, b), control, pending)
            steps_to = []
            if "continuous" in modes:
                k1 = loop.rate(t, z, control.u, control.rate, params)
                steps_to.append(jnp.stack(fused_step(solver, field, t, z, dt, k1, keep)))
            if "sampled" in modes:

                def hold(tt, zz):
                    return loop.held_vector_field(tt, zz, held, params)

                steps_to.append(jnp.stack(fused_step(solver, hold, t, z, dt, hold(t, z), keep)))
            z_new = steps_to[0] if len(steps_to) == 1 else jnp.where(sampled, *steps_to[::-1])
            bad = ~jnp.all(jnp.isfinite(z_new)) | jnp.any(jnp.abs(z_new) > DIVERGENCE)
            nan_if_dead = jnp.where(alive, 1.0, jnp.nan)
            s = loop.surface(t, z, gains, params) * nan_if_dead
            u = jnp.where(sampled, held, control.u) * nan_if_dead
            display = plant.to_display(z[:n_plant], params)
            total = total + jnp.where(n >= first, display, 0.0)
            alive_next = alive & ~bad
            z = jnp.where(alive_next, z_new, z)
            return (z, held, pending, alive_next, total), (s, u)

        start = loop.control(0.0, z0, gains, params)
        carry = (z0, start.u, start, jnp.asarray(True), jnp.zeros((n_plant,)))
        (_, _, _, alive, total), (s, u) = jax.lax.scan(body, carry, jnp.arange(steps))
        mean = jnp.where(alive, total / (steps - first), jnp.nan)
        return s, u, mean

    return jax.vmap(one)(lags, substeps)


@functools.cache
def _jitted():
    import equinox as eqx

    return eqx.filter_jit(_rollouts)


def sweep_traces(scenario: Scenario, lags, substeps, first: int):
    """``(t, s, u, mean, (system, params))``: the traces of s and u (G, N) over the grid
    points (``lags`` [s] and ``substeps``, each a sample time in steps, 0 for continuous,
    flat arrays of G), without the closing row at t1, the mean display state from step
    ``first`` on (G, n), and the closed loop they ran (its lag a placeholder) with its
    parameters: one compiled call."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from .._sim.actuator import Actuator
    from .._sim.build import build_closed_loop

    system, params, x0, config = build_closed_loop(scenario)
    spec = scenario.actuator
    # The lag here is a placeholder each grid point replaces (a fixed one: a float is a
    # static part of the jitted call's key).
    actuator = Actuator(
        lag=1.0,
        rate_limit=None if spec is None else spec.rate_limit,
        deadband=0.0 if spec is None else spec.deadband,
        step=config.dt,
    )
    system = eqx.tree_at(lambda s: s.actuator, system, actuator, is_leaf=lambda x: x is None)
    modes = frozenset(("sampled" if m else "continuous") for m in substeps)
    s, u, mean = _jitted()(
        system,
        {k: jnp.asarray(v, dtype=float) for k, v in scenario.controller.gains.items()},
        jax.tree.map(lambda v: jnp.asarray(v, dtype=float), params),
        jnp.asarray(x0, dtype=float),
        jnp.asarray(lags, dtype=float),
        jnp.asarray(substeps),
        dt=config.dt,
        steps=config.num_steps,
        solver=config.solver,
        modes=modes,
        first=first,
    )
    t = np.arange(config.num_steps) * config.dt
    return t, np.asarray(s), np.asarray(u), np.asarray(mean), (system, params)


def chattering_sweep(
    scenario: Scenario, lags, sample_times, *, gains=None, start=None
) -> ChatteringSweep:
    """The chattering of a scenario's switching law over a grid of actuator lags and sample
    times: simulated (one vmapped, jitted rollout over the grid) and predicted.

    Parameters
    ----------
    scenario : Scenario
        A scenario whose law has a switching term (:func:`smcjax.chattering`), without
        ``[sensor]`` or ``[estimator]``, stepped by a fused solver (``rk4``, ...). Its
        ``[actuator]`` rate limit and deadband stay; its lag and sample time are the grid's.
    lags : sequence of float
        Actuator lags [s], each at least half a step dt.
    sample_times : sequence of float
        Sample times [s], each 0 (continuous mode) or a whole multiple of dt.
    gains : dict, optional
        Gains in place of the scenario's.
    start : float, optional
        Start [s] of each point's steady window (default: half the horizon).

    Returns
    -------
    ChatteringSweep
    """
    if gains is not None:
        scenario = scenario.replace(gains=gains)
    loop = switching_loop(scenario.controller)
    check_sweep_scenario(scenario)
    lags, substeps = check_grid(scenario, lags, sample_times)
    start = steady_start(scenario, start)
    dt = scenario.simulation.dt
    first = int(math.ceil(start / dt - 1e-9))
    grid_lags = np.repeat(np.asarray(lags), len(substeps))
    grid_m = np.tile(np.asarray(substeps), len(lags))
    t, s, u, mean, (system, params) = sweep_traces(scenario, grid_lags, grid_m, first)
    window = slice(first, t.size)
    names = ("frequency", "amplitude_s", "amplitude_u")
    predicted = {name: np.full(len(grid_lags), np.nan) for name in names}
    simulated = {name: np.full(len(grid_lags), np.nan) for name in names}
    for i, (lag, m) in enumerate(zip(grid_lags, grid_m, strict=True)):
        cycle = measure(t[window], s[i, window], u[i, window])
        T = m * dt if m else None
        finite = np.all(np.isfinite(mean[i]))
        gain = input_gain(system, params, mean[i][None]) if finite else math.nan
        guess = predict(loop, Cause(float(lag), 0.0 if T is None else 0.5 * T, T), gain)
        for name in names:
            for table, value in ((simulated, cycle), (predicted, guess)):
                v = getattr(value, name)
                table[name][i] = np.nan if v is None else v
    shape = (len(lags), len(substeps))
    return ChatteringSweep(
        law=scenario.controller.name,
        switching=scenario.controller.switching,
        lags=np.asarray(lags),
        sample_times=np.asarray(substeps) * dt,
        predicted={k: v.reshape(shape) for k, v in predicted.items()},
        simulated={k: v.reshape(shape) for k, v in simulated.items()},
        start=start,
    )
