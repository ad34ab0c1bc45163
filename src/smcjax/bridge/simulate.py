"""The ideal sampled closed loop, in NumPy: what ``smcjax simulate --mode sampled`` computes.

With an ideal sensor and valve and no noise the bridge's law driving the bridge's tank model
must reproduce the JAX core's sampled-mode trace. The loop is:

* at t_k = k Ts measure h_k = h(V(t_k)), evaluate the law (5.9) with the integral I_k, hold
  u_k and update I_{k+1} (conditional integration);
* integrate V over [t_k, t_k + Ts] with m = Ts/dt classic RK4 steps of size dt, u_k held.

The trace has one row per dt step, t_i = i dt for i = 0..N, N = round(t1/dt), like the core's
CSV: h_i the level, and u, e, s the values of the most recent sample (held between samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gains import GainsFile, Reference
from .law import PiSmcLaw
from .tank import level_from_volume, rk4_step, volume_from_level


@dataclass(frozen=True)
class SampledTrace:
    """The ideal sampled closed loop on the dt grid (float64 arrays of length N + 1)."""

    t: np.ndarray
    h: np.ndarray
    u: np.ndarray
    e: np.ndarray
    s: np.ndarray
    integral: np.ndarray
    substeps: int

    @property
    def sample_rows(self) -> np.ndarray:
        """Row indices of the sample instants t_k = k Ts (every ``substeps``-th row)."""
        return np.arange(0, self.t.size, self.substeps)


def simulate_sampled(
    config: GainsFile,
    *,
    t1: float | None = None,
    reference: Reference | None = None,
    bumpless_output: float | None = None,
) -> SampledTrace:
    """Run the law and the tank model in the core's sampled mode.

    Parameters
    ----------
    config : GainsFile
        Gains, law settings, tank, reference and simulation settings (dt, Ts, x0, t1).
    t1 : float, optional
        Length [s]; default the scenario's t1.
    reference : Reference, optional
        Replaces the scenario's reference.
    bumpless_output : float, optional
        If given, the integral starts bumpless from this inflow instead of I_0 = 0.

    Returns
    -------
    SampledTrace
    """
    sim = config.simulation
    plant = config.plant
    reference = config.reference if reference is None else reference
    t_end = sim.t1 if t1 is None else float(t1)
    dt = sim.dt
    m = sim.substeps
    rows = round(t_end / dt) + 1
    # The law computes with its model (nominal parameters) and is limited by the true tank's
    # inflow range, as the core's closed loop is; ``plant`` is the simulated tank.
    law = PiSmcLaw(
        config.gains,
        config.settings,
        config.model,
        sample_time=sim.sample_time,
        output_limits=config.output_limits,
    )

    t = np.arange(rows, dtype=np.float64) * dt
    h = np.empty(rows)
    u = np.empty(rows)
    e = np.empty(rows)
    s = np.empty(rows)
    integral = np.empty(rows)

    volume = volume_from_level(sim.x0, plant)
    held = (0.0, 0.0, 0.0, 0.0)
    for i in range(rows):
        t_i = i * dt
        level = level_from_volume(volume, plant)
        if i % m == 0:
            # t_k = k Ts, as the core computes it (not i dt, which can differ by an ulp).
            setpoint, rate = reference((i // m) * law.sample_time)
            if i == 0 and bumpless_output is not None:
                law.bumpless(level, setpoint, bumpless_output, rate)
            integral_before = law.integral
            out = law(level, setpoint, rate)
            step = law.last
            held = (out, step.e, step.s, integral_before)
        h[i] = level
        u[i], e[i], s[i], integral[i] = held
        if i + 1 < rows:
            volume = rk4_step(t_i, volume, held[0], dt, plant)
    return SampledTrace(t=t, h=h, u=u, e=e, s=s, integral=integral, substeps=m)
