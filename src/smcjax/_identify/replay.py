"""The replay: the logged input held between samples, integrated open loop through the plant.

Sample k of the log holds (t_k, u_k, y_k). The input is held from t_k to t_{k+1} (zero-order,
as the rig applied it); each interval is integrated by classic RK4 in
ceil((t_{k+1} - t_k) / dt) equal substeps, dt the scenario's step, so that samples need not lie
on the dt grid (:func:`make_schedule`). Only the plant interface is used (``to_state``,
``dynamics``, ``output``, ``input_bounds``, ``default_params``), so a user's plant works as a
built-in one does. The scenario's disturbance is not replayed: whatever disturbed the run is
in its log. A replay whose state becomes non-finite or exceeds :data:`DIVERGENCE_THRESHOLD`
is frozen at its last finite state, so that a bad trial step of the solver is a large
residual, not a NaN.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._sim.solvers import rk4_step
from .log import ExperimentLog

DIVERGENCE_THRESHOLD = 1e6


def observed_component(plant, params, x0_display) -> int | None:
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
