"""The ideal sampled closed loop, in NumPy: what ``smcjax simulate --mode sampled`` computes.

With an ideal valve the bridge's law driving the bridge's tank model must reproduce the JAX
core's sampled-mode trace. The loop is:

* at t_k = k Ts measure h_k = h(V(t_k)); with the scenario's ``[sensor]`` and ``[estimator]``
  the law reads what the JAX loop's reads (``smcjax.bridge.feedback``: the reading under a
  replayed noise realisation, quantised and delayed, then the estimate); evaluate the law
  (5.9) with the integral I_k (and the ESO's compensation), hold u_k and update I_{k+1}
  (conditional integration) and the estimator's state;
* integrate V over [t_k, t_k + Ts] with m = Ts/dt classic RK4 steps of size dt, u_k held.

The trace has one row per dt step, t_i = i dt for i = 0..N, N = round(t1/dt), like the core's
CSV: h_i the level, u the command of the most recent sample (held between samples), e and s
the true loop's at t_i (e = h_d(t_i) - h_i, s = Kp e + Ki I_k, as the core records them:
what the law saw is its own business), and the estimator's state z_k of that sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._spec.errors import ConfigError
from .._spec.noise import NoiseRealisation
from .feedback import feedback_for
from .gains import GainsFile, Reference
from .law import PiSmcLaw
from .tank import level_from_volume, rk4_step, volume_from_level


@dataclass(frozen=True)
class SampledTrace:
    """The ideal sampled closed loop on the dt grid (float64 arrays of length N + 1; the
    estimator's state of shape (N + 1, n_e), n_e = 0 without one, its columns
    ``estimator_names``)."""

    t: np.ndarray
    h: np.ndarray
    u: np.ndarray
    e: np.ndarray
    s: np.ndarray
    integral: np.ndarray
    substeps: int
    estimator_state: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    estimator_names: tuple = ()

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
    noise: Any = None,
) -> SampledTrace:
    """Run the law and the tank model in the core's sampled mode.

    Parameters
    ----------
    config : GainsFile
        Gains, law settings, tank, reference and simulation settings (dt, Ts, x0, t1), and
        the scenario's ``[sensor]`` and ``[estimator]`` where it has them.
    t1 : float, optional
        Length [s]; default the scenario's t1.
    reference : Reference, optional
        Replaces the scenario's reference.
    bumpless_output : float, optional
        If given, the integral starts bumpless from this inflow instead of I_0 = 0.
    noise : NoiseRealisation or array of shape (K, m), optional
        The sensor's noise sigma_i xi_(k, i) at samples k = 0 .. K - 1, K at least
        N / m + 1: a realisation exported from the JAX core (``smcjax simulate
        --export-noise``, ``smcjax.sensor_noise``; read with ``smcjax._spec.noise.read_noise``),
        with which the trace is the core's. None (default): no noise (the bridge cannot
        draw the core's); the sensor's quantisation and delay still apply.

    Returns
    -------
    SampledTrace

    Raises
    ------
    ConfigError
        ``noise`` without a ``[sensor]``, of the wrong shape, sampled at another period or
        too short for the run.
    """
    sim = config.simulation
    plant = config.plant
    reference = config.reference if reference is None else reference
    t_end = sim.t1 if t1 is None else float(t1)
    dt = sim.dt
    m = sim.substeps
    rows = round(t_end / dt) + 1
    samples = (rows - 1) // m + 1  # k = 0 .. N/m: the last grid point is a sample too
    if isinstance(noise, NoiseRealisation) and config.sensor is not None:
        noise.check(config.sensor.measure, sim.sample_time, samples)
    feedback = feedback_for(config, noise=noise)
    if feedback is not None and feedback.noise is not None:
        if feedback.noise.shape[0] < samples:
            raise ConfigError(
                f"the noise realisation has {feedback.noise.shape[0]} samples; the run needs "
                f"{samples} (k = 0 .. {samples - 1})"
            )
    # The law computes with its model (nominal parameters) and is limited by the true tank's
    # inflow range, as the core's closed loop is; ``plant`` is the simulated tank.
    law = PiSmcLaw(
        config.gains,
        config.settings,
        config.model,
        sample_time=sim.sample_time,
        output_limits=config.output_limits,
    )
    names = () if feedback is None else feedback.state_names

    t = np.arange(rows, dtype=np.float64) * dt
    h = np.empty(rows)
    u = np.empty(rows)
    e = np.empty(rows)
    s = np.empty(rows)
    integral = np.empty(rows)
    estimator_state = np.empty((rows, len(names)))

    gains = config.gains
    volume = volume_from_level(sim.x0, plant)
    held = (0.0, 0.0)
    state = np.zeros(len(names))
    for i in range(rows):
        t_i = i * dt
        level = level_from_volume(volume, plant)
        if i % m == 0:
            k = i // m
            seen, compensation = level, None
            if feedback is not None:
                seen = feedback.sense(level, k, elapsed=law.sample_time, restart=i == 0)
                compensation = feedback.compensation()
                state = feedback.flat_state()
            # t_k = k Ts, as the core computes it (not i dt, which can differ by an ulp).
            setpoint, rate = reference(k * law.sample_time)
            if i == 0 and bumpless_output is not None:
                law.bumpless(seen, setpoint, bumpless_output, rate)
            integral_before = law.integral
            out = law(seen, setpoint, rate, compensation=compensation)
            if feedback is not None:
                feedback.commit(out)
            held = (out, integral_before)
        h[i] = level
        u[i], integral[i] = held
        # The record is the true loop's, at t_i (the core's StepRecord).
        e[i] = reference(t_i)[0] - level
        s[i] = gains.Kp * e[i] + gains.Ki * held[1]
        estimator_state[i] = state
        if i + 1 < rows:
            volume = rk4_step(t_i, volume, held[0], dt, plant)
    return SampledTrace(
        t=t,
        h=h,
        u=u,
        e=e,
        s=s,
        integral=integral,
        substeps=m,
        estimator_state=estimator_state,
        estimator_names=names,
    )
