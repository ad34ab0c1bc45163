"""Closed-loop performance metrics, accumulated online during the rollout.

Every metric is updated step by step inside the integration scan, so a tuning rollout keeps
O(state) memory and never stores a trajectory, and the tuner and ``smcjax simulate`` compute
the same numbers from the same code. Integrals use the trapezoidal rule on the time grid.

Definitions (docs/metrics.md has the full list): with y0 = y(0), y_f = y_d(t1) and the
manoeuvre size S (|y_f - y0| for constant and step references, the amplitude for a sine),

- ``ise``, ``iae``, ``itae``: int e^2, int |e|, int t |e| dt (2.36);
- ``rise_time``: from the first time y has covered 10 % of y_f - y0 to the first time it has
  covered 90 % (NaN if it never does);
- ``settling_time``: the first time after which |e| stays within ``band`` S (NaN if it is
  outside at t1);
- ``overshoot``: the largest excursion of y beyond y_f in the direction of travel, >= 0;
- ``steady_state_error``: the mean |e| over the last 10 % of the horizon;
- ``reaching_time``: the first time |s| <= phi (NaN if never);
- ``chattering``: the total variation of u, sum |u_n - u_{n-1}|;
- ``chattering_hf_power``: the mean square of u minus its first-order low-pass (time constant
  ``hf_tau``), the power of u above about 1/(2 pi hf_tau) Hz;
- ``effort``: int u^2 dt; ``max_abs_u``;
- ``near_singular_steps``: grid points with |G| < the plant's g_min; ``min_abs_g``: min |G|;
- ``lyapunov_fraction``: among grid points with |s| > phi, the fraction with s s' <= 0, the
  numerical check of V' = s s' <= 0 outside the boundary layer (3.20)-(3.29); 1 if none.
"""

from typing import NamedTuple

import jax.numpy as jnp

METRIC_NAMES = (
    "ise",
    "iae",
    "itae",
    "rise_time",
    "settling_time",
    "overshoot",
    "steady_state_error",
    "reaching_time",
    "chattering",
    "chattering_hf_power",
    "effort",
    "max_abs_u",
    "near_singular_steps",
    "min_abs_g",
    "lyapunov_fraction",
)


class StepRecord(NamedTuple):
    """What the closed loop looks like at one grid point."""

    t: object
    y: object
    e: object
    u: object
    s: object
    ds: object
    abs_g: object


class MetricState(NamedTuple):
    ise: object
    iae: object
    itae: object
    effort: object
    tv_u: object
    u_prev: object
    u_lowpass: object
    hf_energy: object
    max_abs_u: object
    t10: object
    t90: object
    t_last_out: object
    overshoot: object
    tail_abs_e: object
    reach: object
    n_singular: object
    min_abs_g: object
    n_outside: object
    n_outside_ok: object
    started: object


class MetricContext(NamedTuple):
    """Per-rollout constants the metrics are measured against."""

    y0: object
    y_final: object
    scale: object
    t1: float
    dt: float
    band: float
    hf_tau: float
    boundary: float
    g_threshold: object


def init_metrics() -> MetricState:
    zero = jnp.asarray(0.0)
    nan = jnp.asarray(jnp.nan)
    return MetricState(
        ise=zero,
        iae=zero,
        itae=zero,
        effort=zero,
        tv_u=zero,
        u_prev=zero,
        u_lowpass=zero,
        hf_energy=zero,
        max_abs_u=zero,
        t10=nan,
        t90=nan,
        t_last_out=jnp.asarray(-jnp.inf),
        overshoot=zero,
        tail_abs_e=zero,
        reach=nan,
        n_singular=jnp.asarray(0, dtype=jnp.int32),
        min_abs_g=jnp.asarray(jnp.inf),
        n_outside=jnp.asarray(0, dtype=jnp.int32),
        n_outside_ok=jnp.asarray(0, dtype=jnp.int32),
        started=jnp.asarray(False),
    )


def update_metrics(m: MetricState, r: StepRecord, weight, ctx: MetricContext) -> MetricState:
    """Fold one grid point, with trapezoidal ``weight`` (dt/2 at the ends, dt inside)."""
    abs_e = jnp.abs(r.e)
    abs_u = jnp.abs(r.u)
    travel = ctx.y_final - ctx.y0
    direction = jnp.where(travel >= 0, 1.0, -1.0)
    safe_travel = jnp.where(travel == 0, 1.0, travel)
    progress = jnp.where(travel == 0, 1.0, (r.y - ctx.y0) / safe_travel)
    # First-order low-pass of u, exact discretisation; the high-pass residual is u - lowpass.
    decay = jnp.exp(-ctx.dt / ctx.hf_tau)
    u_lowpass = jnp.where(m.started, decay * m.u_lowpass + (1.0 - decay) * r.u, r.u)
    outside = jnp.abs(r.s) > ctx.boundary
    tail_start = 0.9 * ctx.t1 - 1e-12
    in_tail = r.t >= tail_start
    # The first tail point closes the tail's trapezoid: half weight, like the last one.
    tail_weight = jnp.where(r.t - ctx.dt < tail_start, 0.5 * ctx.dt, weight)
    return MetricState(
        ise=m.ise + weight * r.e**2,
        iae=m.iae + weight * abs_e,
        itae=m.itae + weight * r.t * abs_e,
        effort=m.effort + weight * r.u**2,
        tv_u=m.tv_u + jnp.where(m.started, jnp.abs(r.u - m.u_prev), 0.0),
        u_prev=r.u,
        u_lowpass=u_lowpass,
        hf_energy=m.hf_energy + weight * (r.u - u_lowpass) ** 2,
        max_abs_u=jnp.maximum(m.max_abs_u, abs_u),
        t10=jnp.where(jnp.isnan(m.t10) & (progress >= 0.1), r.t, m.t10),
        t90=jnp.where(jnp.isnan(m.t90) & (progress >= 0.9), r.t, m.t90),
        t_last_out=jnp.where(abs_e > ctx.band * ctx.scale, r.t, m.t_last_out),
        overshoot=jnp.maximum(m.overshoot, direction * (r.y - ctx.y_final)),
        tail_abs_e=m.tail_abs_e + jnp.where(in_tail, tail_weight * abs_e, 0.0),
        reach=jnp.where(jnp.isnan(m.reach) & ~outside, r.t, m.reach),
        n_singular=m.n_singular + (r.abs_g < ctx.g_threshold).astype(jnp.int32),
        min_abs_g=jnp.minimum(m.min_abs_g, r.abs_g),
        n_outside=m.n_outside + outside.astype(jnp.int32),
        n_outside_ok=m.n_outside_ok + (outside & (r.s * r.ds <= 0.0)).astype(jnp.int32),
        started=jnp.asarray(True),
    )


def finalize_metrics(m: MetricState, ctx: MetricContext, diverged) -> dict:
    """The metric dict. A diverged rollout keeps what it measured up to the divergence."""
    settled_at = jnp.where(
        jnp.isneginf(m.t_last_out),
        0.0,
        jnp.where(m.t_last_out >= ctx.t1 - 0.5 * ctx.dt, jnp.nan, m.t_last_out + ctx.dt),
    )
    # The tail starts at the first grid point at or after 0.9 t1.
    tail_length = ctx.t1 - ctx.dt * jnp.ceil(0.9 * ctx.t1 / ctx.dt - 1e-9)
    outside = m.n_outside.astype(float)
    lyap = jnp.where(outside > 0, m.n_outside_ok.astype(float) / jnp.maximum(outside, 1.0), 1.0)
    return {
        "ise": m.ise,
        "iae": m.iae,
        "itae": m.itae,
        "rise_time": m.t90 - m.t10,
        "settling_time": jnp.where(diverged, jnp.nan, settled_at),
        "overshoot": m.overshoot,
        "steady_state_error": m.tail_abs_e / tail_length,
        "reaching_time": m.reach,
        "chattering": m.tv_u,
        "chattering_hf_power": m.hf_energy / ctx.t1,
        "effort": m.effort,
        "max_abs_u": m.max_abs_u,
        "near_singular_steps": m.n_singular,
        "min_abs_g": m.min_abs_g,
        "lyapunov_fraction": lyap,
    }
