"""Hand-written Numba kernels of every example scenario's closed loop: the compiled limit.

Each kernel evaluates the same swarm cost as ``smcjax.swarm_cost`` on one scenario file of
``examples/``, written from the scenario's numbers alone (``tomllib``, no smcjax import):
the same law, the same solver (classic RK4), the same hold and the same cost terms. The time
loop is outer and the particle loop innermost over ``(P,)`` arrays, branch-free so that LLVM
can vectorise it; everything that depends only on time (reference, its derivatives, the
disturbance at each RK4 stage, the tank's leak switch) is tabulated once per scenario.

Closed loop of a ``sampled`` scenario (the thesis's examples but Van der Pol, whose
continuous PID-SMC loop is ``_baselines.numba_swarm_cost``), with ``sample_time = dt`` as in
every sampled example:

- at t_n the controller reads the state, computes ``u_raw`` and ``u = clip(u_raw, lo, hi)``
  and the integral rate ``e``, frozen to 0 while ``sign(G) e (u_raw - u) > 0``
  (conditional integration);
- the plant is integrated over [t_n, t_n + dt] by RK4 with u held; a step whose state (the
  integral included) is non-finite or beyond 1e6 ends the rollout at ``+inf``;
- then I += dt * rate (forward Euler at the sample).

Cost: the trapezoidal ISE (2.36) of e over the grid t_0..t_N plus ``weights.chattering`` times
the total variation of u over the grid, sum |u_n - u_{n-1}|, with u_N the law's input at t_N.

Laws (docs/derivations.md; sat(v) = clip(v, -1, 1), |s|^0.5 a square root):

- ``pid_smc`` (3.19): s = Kp e + Kd e' + Ki I, y''* = r'' + (Ki e + Kp e' + k s + ksc |s|^a
  sat(s/phi)) / Kd;
- ``pi_smc`` (5.9): s = Kp e + Ki I, y'* = r' + (Ki e + k s + ksc |s|^a sat(s/phi)) / Kp;
- ``pi_2smc_pd`` (4.6, 4.10, 4.12): the blend of the PI-2SMC and PD-SMC demands on y''.

Plants invert y^(r)* = F + G u (the pendulum's G regularised to +-g_min below g_min); the
tank is integrated in its volume V and its level is h = cbrt(3 H^2 V / (pi R^2)), the cube
root written out inline (:func:`_cbrt_positive`, the arithmetic of libm's and smcjax's).

Closed loop of a ``continuous`` scenario on a plant in normal form x1' = x2, x2' = F + G u + d
(Van der Pol (2.47), the DC motor of ``examples/dc_motor.py``): the control, its clip and the
integral state's rate are evaluated at every RK4 stage from the stage's state and time, the
integral state (I = int e, or the super-twisting law's v) is the third RK4 component, frozen
by the same conditional integration, sign(du/dI) rate (u_raw - u) > 0, with du/dv = -1/G for
the super-twisting law. Cost: the trapezoidal ISE of e over the grid. Laws (docs/derivations.md,
"Beyond the thesis"; sw the scenario's switching function, sign, sat(s/phi) or tanh(s/phi)):

- ``smc`` (2.7, 2.23): s = e' + lam e, y''* = r'' + lam e' + eps sw(s) + k s;
- ``super_twisting``: s = e' + lam e, y''* = r'' + lam e' + k1 |s|^(1/2) sw(s) - v,
  v' = -k2 sw(s);
- ``terminal``: q = e'^2 + eps^2, s = e + e' q^((gamma-1)/2) / beta,
  y''* = r'' + beta e' q^((3-gamma)/2) / (gamma e'^2 + eps^2) + k sw(s). Both powers come
  from one libm ``pow``, q^((3-gamma)/2) = q / q^((gamma-1)/2) (the same value to a few ulps),
  where smcjax evaluates two;
- ``twisting``: y''* = r'' + r1 sw(e) + r2 sw(e');
- ``quasi_continuous``: y''* = r'' + k (e' + |e|^(1/2) sign e) / (|e'| + |e|^(1/2)) (0 at the
  origin);
- ``adaptive_smc``: s = e' + lam e, y''* = r'' + lam e' + K sw(s), the gain K the state,
  K' = kbar |s| sign(|s| - eps) while K > mu, mu otherwise, K(0) = mu, no anti-windup;
- ``fixed_time``: y''* = r'' + lam e' + (k1 |s|^p + k2 |s|^q) sw(s);
- ``predefined_time``: y''* = r'' + lam e' + exp(|s|^p) |s|^(1 - p) sw(s) / (p Tc), with
  |s|^(1 - p) = |s| / |s|^p (one ``pow``, as smcjax's);
- ``fast_terminal``: the terminal law's powers plus |e|^rho, s = e + c |e|^rho sign(e) +
  e' q^((gamma-1)/2) / beta, y''* = r'' + beta (1 + c rho |e|^rho / |e|) e' (q / q^((gamma-1)/2))
  / (gamma e'^2 + eps^2) + k sw(s) (two ``pow`` per stage);
- ``integral_smc``: s = e' - w, w' = -Kp e - Kd e', w(0) = e'(0), y''* = r'' + Kp e + Kd e' +
  k sw(s), no anti-windup;
- ``adaptive_super_twisting`` (a kernel of two states, :func:`_continuous_kernel2`):
  y''* = r'' + lam e' + alpha |s|^(1/2) sw(s) - v, v' = -2 eps alpha sw(s) (du/dv = -1/G),
  alpha' = omega sign(|s| - mu) while alpha > alpha_m, omega otherwise; v(0) = 0,
  alpha(0) = alpha_m.

The kernels evaluate |s|^p with libm's ``pow``; smcjax as exp(p log |s|) (XLA:CPU's float64
``power`` is a call per element, its ``exp`` and ``log`` vector polynomials): the same values
to a few ulps.

Closed loop of a ``sampled`` scenario on a normal-form plant (:func:`_sampled_kernel`): at each
sample t_k = k T the law reads the state and u = clip(u_raw) is held over the m = T/dt RK4
substeps (the particle loop innermost), the ISE over the dt grid; no law state. Laws, with
sign: ``smc`` with its switching term explicit (sign(s_k)) or implicit (sigma_k =
sat((1 - k T) s_k / (eps T)), docs/derivations.md, "Implicit discretisation"), and
``discrete_smc``, y''* = r'' + (lam e' + q s + eps sigma_k) / (1 + lam T/2).

The DC motor with current lag (``dc_motor_lag``, relative degree 3: theta, omega, a) under
``hosm``, y^(3)* = r^(3) + k Psi_(2,3)(e, e'/lam, e''/lam^2) with Levant's coefficients (1, 2),
continuous (the law at every RK4 stage, as above) or sampled with sample_time = dt.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
BLOWUP = 1e6

_JIT = {"fastmath": False, "error_model": "numpy", "cache": False}
_INLINE = {"inline": "always", "fastmath": False, "error_model": "numpy"}

PENDULUM_DEFAULTS = {"M": 1.0, "m": 0.1, "I": 0.006, "l": 0.3, "g": 9.8, "b": 0.0, "g_min": 0.05}
VAN_DER_POL_DEFAULTS = {"a": 2.0, "mu": 3.0, "b": 1.0}
# examples/dc_motor.py's MotorParams (the user plant's defaults; the scenario overrides none).
DC_MOTOR_DEFAULTS = {"J": 0.01, "b": 0.1, "K": 0.05, "R": 1.0, "mgl": 0.05}
# The dc_motor_lag plant's registry defaults.
BALL_AND_BEAM_DEFAULTS = {"B": 5.0 / 7.0, "g": 9.81, "g_min": 0.5}
CRANE_DEFAULTS = {"M": 1.0, "m": 0.5, "l": 1.0, "g": 9.81}
LEVITATION_DEFAULTS = {"m": 0.05, "c": 1e-4, "a": 0.0, "b": 0.0, "g": 9.81}
DC_MOTOR_LAG_DEFAULTS = {"J": 0.01, "b": 0.1, "K": 0.05, "R": 1.0, "L": 0.05, "mgl": 0.05}
TANK_DEFAULTS = {
    "R": 17.5,
    "H": 70.0,
    "discharge": 55.0,
    "F_in_max": 400.0 * 1000.0 / 3600.0,
    "leak": 0.0,
    "leak_start": 0.0,
}


# ---------------------------------------------------------------------------------------------
# Time-only signals.
# ---------------------------------------------------------------------------------------------


def _reference(spec: dict, t: np.ndarray, order: int = 2) -> np.ndarray:
    """``(r, r', ..., r^(order))`` at the times ``t``, shape (len(t), order + 1)."""
    kind = spec.get("kind", "constant")
    zero = np.zeros_like(t)
    if kind == "constant":
        return np.stack([zero + float(spec.get("value", 0.0)), *[zero] * order], axis=1)
    if kind == "sine":
        a, w = float(spec.get("amplitude", 1.0)), float(spec.get("omega", 1.0))
        off = float(spec.get("offset", 0.0))
        columns = [off + a * np.sin(w * t), a * w * np.cos(w * t), -a * w**2 * np.sin(w * t)]
        # r^(n) = a w^n sin(w t + n pi/2), as SineReference.derivatives writes it.
        cycle = (np.sin, np.cos, lambda v: -np.sin(v), lambda v: -np.cos(v))
        columns += [a * w**n * cycle[n % 4](w * t) for n in range(3, order + 1)]
        return np.stack(columns[: order + 1], axis=1)
    raise ValueError(f"reference kind {kind!r} is not modelled")


def _disturbance(spec: dict, t: np.ndarray) -> np.ndarray:
    kind = spec.get("kind", "none")
    if kind == "none":
        return np.zeros_like(t)
    if kind == "constant":
        return np.zeros_like(t) + float(spec.get("value", 0.0))
    if kind == "sine":
        return float(spec.get("amplitude", 1.0)) * np.sin(float(spec.get("omega", 1.0)) * t)
    if kind == "pulse":
        area, start = float(spec.get("area", 1.0)), float(spec.get("start", 0.0))
        width = float(spec.get("width", 0.01))
        return np.where((t >= start) & (t < start + width), area / width, 0.0)
    raise ValueError(f"disturbance kind {kind!r} is not modelled")


def _stage_times(n_steps: int, dt: float) -> np.ndarray:
    """(N, 3): t_n, t_n + dt/2 and t_n + dt, with t_n = n dt as the rollout forms them."""
    t = np.arange(n_steps) * dt
    return np.stack([t, t + 0.5 * dt, t + dt], axis=1)


# ---------------------------------------------------------------------------------------------
# Laws: the demanded y^(r)* from (e, e', I) and the reference's derivatives.
# ---------------------------------------------------------------------------------------------


@njit(**_INLINE)
def _sat(v):
    return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)


@njit(**_INLINE)
def _pid_smc(g, p, e, de, integ, rd, rdd, phi):
    kp, ki, kd, kk, ksc = g[p, 0], g[p, 1], g[p, 2], g[p, 3], g[p, 4]
    s = kp * e + kd * de + ki * integ
    law = -kk * s - ksc * math.sqrt(abs(s)) * _sat(s / phi)
    return rdd + (ki * e + kp * de - law) / kd


@njit(**_INLINE)
def _pi_smc(g, p, e, de, integ, rd, rdd, phi):
    kp, ki, kk, ksc = g[p, 0], g[p, 1], g[p, 2], g[p, 3]
    s = kp * e + ki * integ
    law = -kk * s - ksc * math.sqrt(abs(s)) * _sat(s / phi)
    return rd + (ki * e - law) / kp


def _pi_2smc_pd_law(blend: float):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rd, rdd, phi):
        kp, ki, k1, k2 = g[p, 0], g[p, 1], g[p, 2], g[p, 3]
        eps1, eps2, c = g[p, 4], g[p, 5], g[p, 6]
        s = kp * e + ki * integ
        ds = kp * de + ki * e
        power = math.sqrt(abs(s))
        second = -k1 * ds - k2 * s - eps1 * power * _sat(s / phi) - eps2 * power * _sat(ds / phi)
        target_pi = rdd + (ki * de - second) / kp
        s_pd = c * e + de
        first = -k1 * s_pd - eps1 * math.sqrt(abs(s_pd)) * _sat(s_pd / phi)
        target_pd = rdd + c * de - first
        return (1.0 - blend) * target_pi + blend * target_pd

    return law


# Laws of the continuous kernels: ``(y''*, integral rate, sign of du/dI over sign(G))`` from
# (e, e', the integral state) and r''; ``sw`` the scenario's switching function.


def _switch(kind: str):
    if kind == "sign":

        @njit(**_INLINE)
        def sw(s, phi):
            return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else s)

    elif kind == "sat":

        @njit(**_INLINE)
        def sw(s, phi):
            return _sat(s / phi)

    elif kind == "tanh":

        @njit(**_INLINE)
        def sw(s, phi):
            return math.tanh(s / phi)

    else:
        raise ValueError(f"switching {kind!r} is not modelled")
    return sw


def _smc_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        lam, kk, eps = g[0, p], g[1, p], g[2, p]
        s = de + lam * e
        reach = -eps * sw(s, phi) - kk * s
        return rdd + lam * de - reach, e, 1.0

    return law


def _super_twisting_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, v, rdd, phi):
        lam, k1, k2 = g[0, p], g[1, p], g[2, p]
        s = de + lam * e
        a = abs(s)
        switch = sw(s, phi)
        reach = -k1 * (math.sqrt(a) if a > 0.0 else 0.0) * switch + v
        # v' = -k2 sw(s); a larger v lowers y''*, so du/dv has the sign of -G.
        return rdd + lam * de - reach, -k2 * switch, -1.0

    return law


def _terminal_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        beta, gamma, kk, eps = g[0, p], g[1, p], g[2, p], g[3, p]
        q = de * de + eps * eps
        power = q ** (0.5 * (gamma - 1.0)) if q > 0.0 else 0.0
        s = e + de * power / beta
        den = gamma * de * de + eps * eps
        equivalent = de * (q / power) / den if den > 0.0 else 0.0
        return rdd + beta * equivalent + kk * sw(s, phi), e, 1.0

    return law


@njit(**_INLINE)
def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else x)


@njit(**_INLINE)
def _pow0(a, exponent):
    """a^exponent for a >= 0, 0 at a = 0 (exponent > 0), as smcjax's guarded powers."""
    return a**exponent if a > 0.0 else 0.0


def _adaptive_smc_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, gain, rdd, phi):
        lam, kbar, eps, mu = g[0, p], g[1, p], g[2, p], g[3, p]
        s = de + lam * e
        a = abs(s)
        # K' = kbar |s| sign(|s| - eps) above the floor mu, mu at or below it; no anti-windup.
        rate = kbar * a * _sign(a - eps) if gain > mu else mu
        return rdd + lam * de + gain * sw(s, phi), rate, 0.0

    return law


def _fixed_time_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        lam, k1, k2, pp, qq = g[0, p], g[1, p], g[2, p], g[3, p], g[4, p]
        s = de + lam * e
        a = abs(s)
        height = k1 * _pow0(a, pp) + k2 * _pow0(a, qq)
        return rdd + lam * de + height * sw(s, phi), e, 1.0

    return law


def _predefined_time_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        lam, tc, pp = g[0, p], g[1, p], g[2, p]
        s = de + lam * e
        a = abs(s)
        # |s|^(1 - p) = |s| / |s|^p: one pow per stage, as smcjax's.
        w = _pow0(a, pp)
        height = math.exp(w) * (a / w if w > 0.0 else 0.0) / (pp * tc)
        return rdd + lam * de + height * sw(s, phi), e, 1.0

    return law


def _fast_terminal_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        beta, gamma, c, rho, kk, eps = g[0, p], g[1, p], g[2, p], g[3, p], g[4, p], g[5, p]
        q = de * de + eps * eps
        power = q ** (0.5 * (gamma - 1.0)) if q > 0.0 else 0.0
        a = abs(e)
        # |e|^(rho - 1) = |e|^rho / |e|: one pow for the surface and the equivalent term.
        w = _pow0(a, rho)
        s = e + c * w * _sign(e) + de * power / beta
        den = gamma * de * de + eps * eps
        equivalent = de * (q / power) / den if den > 0.0 else 0.0
        slope = 1.0 + c * rho * (w / a if a > 0.0 else 0.0)
        return rdd + beta * slope * equivalent + kk * sw(s, phi), e, 1.0

    return law


def _integral_smc_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, w, rdd, phi):
        kp, kd, kk = g[0, p], g[1, p], g[2, p]
        s = de - w
        # w' = e''_nom = -Kp e - Kd e'; no anti-windup.
        return rdd + kp * e + kd * de + kk * sw(s, phi), -kp * e - kd * de, 0.0

    return law


def _twisting_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        r1, r2 = g[0, p], g[1, p]
        reach = -r1 * sw(e, phi) - r2 * sw(de, phi)
        return rdd - reach, e, 1.0

    return law


def _quasi_continuous_law(sw):
    @njit(**_INLINE)
    def law(g, p, e, de, integ, rdd, phi):
        k = g[0, p]
        a = abs(e)
        root = math.sqrt(a) if a > 0.0 else 0.0
        size = abs(de) + root
        ratio = (de + root * _sign(e)) / size if size > 0.0 else 0.0
        return rdd - (-k * ratio), e, 1.0

    return law


_CONTINUOUS_LAWS = {
    "smc": _smc_law,
    "super_twisting": _super_twisting_law,
    "terminal": _terminal_law,
    "adaptive_smc": _adaptive_smc_law,
    "fixed_time": _fixed_time_law,
    "predefined_time": _predefined_time_law,
    "fast_terminal": _fast_terminal_law,
    "integral_smc": _integral_smc_law,
    "twisting": _twisting_law,
    "quasi_continuous": _quasi_continuous_law,
}


def _continuous_start(controller: str, gains, x0, sig0):
    """The law's state at t = 0 per particle ((D, P) gain rows): 0, the adaptive gain's floor
    mu, or integral SMC's w(0) = e'(0)."""
    if controller == "adaptive_smc":
        return np.ascontiguousarray(gains[3])
    if controller == "integral_smc":
        return np.full(gains.shape[1], sig0[1] - x0[1])
    return np.zeros(gains.shape[1])


def _adaptive_super_twisting_law(sw):
    """``(y''*, v', du/dv sign over sign(G), alpha', its sign)``: the two-state law."""

    @njit(**_INLINE)
    def law(g, p, e, de, v, gain, rdd, phi):
        lam, omega, eps, mu, alpha_m = g[0, p], g[1, p], g[2, p], g[3, p], g[4, p]
        s = de + lam * e
        a = abs(s)
        switch = sw(s, phi)
        reach = -gain * (math.sqrt(a) if a > 0.0 else 0.0) * switch + v
        rise = omega * _sign(a - mu) if gain > alpha_m else omega
        return rdd + lam * de - reach, -2.0 * eps * gain * switch, -1.0, rise, 0.0

    return law


@njit(**_INLINE)
def _van_der_pol_terms(x1, x2, pm):
    return -pm[0] * x1 + pm[1] * (1.0 - x1 * x1) * x2, pm[2]


@njit(**_INLINE)
def _double_integrator_terms(x1, x2, pm):
    # pm = (1/m, g_min = 0): y'' = u / m.
    return 0.0, pm[0]


@njit(**_INLINE)
def _levitation_terms(x1, x2, pm):
    # pm = (c/m, a, b/m, g, g_min = 0): x'' = g - (b/m) v - (c/m) u / (a + x)^2.
    gap = pm[1] + x1
    return pm[3] - pm[2] * x2, -pm[0] / (gap * gap)


@njit(**_INLINE)
def _dc_motor_terms(x1, x2, pm):
    # pm = (b/J + K^2/(J R), mgl/J, K/(J R)), formed once as examples/dc_motor.py forms them.
    return -pm[0] * x2 - pm[1] * math.sin(x1), pm[2]


# ---------------------------------------------------------------------------------------------
# Kernels, one per plant.
# ---------------------------------------------------------------------------------------------


def _pendulum_kernel(law, cart: bool):
    """The reduced pendulum (theta, omega) or, with ``cart``, the cart-pole (x, v, theta,
    omega), both under a cart force with |u| <= u_limit (Table 2.1 parameters, b = 0)."""

    # x * x rather than x ** 2 throughout the kernels: Numba's integer power is a loop.
    @njit(**_INLINE)
    def accel(v, th, om, force, pm):
        big_m, m, inertia_c, ell, grav, b = pm[0], pm[1], pm[2], pm[3], pm[4], pm[5]
        sn, cs = math.sin(th), math.cos(th)
        ml = m * ell
        inertia = inertia_c + m * (ell * ell)
        det = (big_m + m) * inertia - (ml * ml) * (cs * cs)
        rhs = force - b * v + ml * (om * om) * sn
        x_acc = (inertia * rhs - ml * cs * ml * grav * sn) / det
        th_acc = ((big_m + m) * ml * grav * sn - ml * cs * rhs) / det
        return x_acc, th_acc

    @njit(**_INLINE)
    def affine(v, th, om, pm):
        big_m, m, inertia_c, ell, grav, b = pm[0], pm[1], pm[2], pm[3], pm[4], pm[5]
        sn, cs = math.sin(th), math.cos(th)
        ml = m * ell
        inertia = inertia_c + m * (ell * ell)
        det = (big_m + m) * inertia - (ml * ml) * (cs * cs)
        f = ((big_m + m) * ml * grav * sn - ml * cs * (-b * v + ml * (om * om) * sn)) / det
        return f, -ml * cs / det

    @njit(**_INLINE)
    def control(g, p, pos, v, th, om, integ, r, rd, rdd, pm, phi, u_lim):
        e = r - th
        de = rd - om
        target = law(g, p, e, de, integ, rd, rdd, phi)
        f, gain = affine(v, th, om, pm)
        g_min = pm[6]
        reg = (g_min if gain >= 0.0 else -g_min) if abs(gain) < g_min else gain
        u_raw = (target - f) / reg
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        direction = 1.0 if gain >= 0.0 else -1.0
        rate = 0.0 if direction * e * (u_raw - u) > 0.0 else e
        return u, e, rate

    @njit(**_JIT)
    def kernel(g, x0, sig, dist, pm, dt, phi, u_lim, w_tv, blowup):
        n = g.shape[0]
        pos = np.full(n, x0[0])
        vel = np.full(n, x0[1])
        th = np.full(n, x0[2])
        om = np.full(n, x0[3])
        integ = np.zeros(n)
        ise = np.zeros(n)
        tv = np.zeros(n)
        u_prev = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            r, rd, rdd = sig[step, 0], sig[step, 1], sig[step, 2]
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y0, y1, y2, y3, yi = pos[p], vel[p], th[p], om[p], integ[p]
                u, e, rate = control(g, p, y0, y1, y2, y3, yi, r, rd, rdd, pm, phi, u_lim)
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                change = abs(u - u_prev[p]) if step > 0 else 0.0
                tv[p] += change if ok_before else 0.0
                u_prev[p] = u
                if cart:
                    a1, b1 = accel(y1, y2, y3, u, pm)
                    q1, q2 = y1 + half * a1, y2 + half * y3
                    q3 = y3 + half * (b1 + da)
                    a2, b2 = accel(q1, q2, q3, u, pm)
                    r1, r2 = y1 + half * a2, y2 + half * q3
                    r3 = y3 + half * (b2 + db)
                    a3, b3 = accel(r1, r2, r3, u, pm)
                    s1, s2 = y1 + dt * a3, y2 + dt * r3
                    s3 = y3 + dt * (b3 + db)
                    a4, b4 = accel(s1, s2, s3, u, pm)
                    n0 = y0 + dt6 * (y1 + 2.0 * q1 + 2.0 * r1 + s1)
                    n1 = y1 + dt6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                    n2 = y2 + dt6 * (y3 + 2.0 * q3 + 2.0 * r3 + s3)
                    n3 = y3 + dt6 * ((b1 + da) + 2.0 * (b2 + db) + 2.0 * (b3 + db) + (b4 + dc))
                else:
                    _, b1 = accel(0.0, y2, y3, u, pm)
                    q2, q3 = y2 + half * y3, y3 + half * (b1 + da)
                    _, b2 = accel(0.0, q2, q3, u, pm)
                    r2, r3 = y2 + half * q3, y3 + half * (b2 + db)
                    _, b3 = accel(0.0, r2, r3, u, pm)
                    s2, s3 = y2 + dt * r3, y3 + dt * (b3 + db)
                    _, b4 = accel(0.0, s2, s3, u, pm)
                    n0, n1 = y0, y1
                    n2 = y2 + dt6 * (y3 + 2.0 * q3 + 2.0 * r3 + s3)
                    n3 = y3 + dt6 * ((b1 + da) + 2.0 * (b2 + db) + 2.0 * (b3 + db) + (b4 + dc))
                ok = (
                    ok_before
                    & (abs(n0) <= blowup)
                    & (abs(n1) <= blowup)
                    & (abs(n2) <= blowup)
                    & (abs(n3) <= blowup)
                    & (abs(yi) <= blowup)
                )
                alive[p] = ok
                pos[p] = n0 if ok else y0
                vel[p] = n1 if ok else y1
                th[p] = n2 if ok else y2
                om[p] = n3 if ok else y3
                integ[p] = yi + dt * rate if ok else yi
        costs = np.empty(n)
        r, rd, rdd = sig[n_steps, 0], sig[n_steps, 1], sig[n_steps, 2]
        for p in range(n):
            u, e, _ = control(
                g, p, pos[p], vel[p], th[p], om[p], integ[p], r, rd, rdd, pm, phi, u_lim
            )
            total = ise[p] + 0.5 * dt * e * e + w_tv * (tv[p] + abs(u - u_prev[p]))
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return kernel


def _bitcast(source, target):
    """A Numba function reinterpreting a ``source`` scalar's bits as ``target`` (LLVM's
    ``bitcast``: vectorisable, no memory)."""

    @intrinsic
    def cast(typingctx, x):
        if x != source:
            return None

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], context.get_value_type(target))

        return target(source), codegen

    return cast


_float_bits = _bitcast(types.float64, types.uint64)
_bits_float = _bitcast(types.uint64, types.float64)


# FreeBSD s_cbrt.c's constants (the algorithm written out below; smcjax._sim.cube_root's too).
_CBRT_B1 = np.uint64(715094163)
_CBRT_P = (
    1.87595182427177009643,
    -1.88497979543377169875,
    1.621429720105354466140,
    -0.758397934778766047437,
    0.145996192886612446982,
)
_U32, _U33 = np.uint64(32), np.uint64(33)
_HIGH_MASK, _THIRD = np.uint64(0x7FFFFFFF), np.uint64(0xAAAAAAAB)
_ROUND_23, _KEEP_23 = np.uint64(0x80000000), np.uint64(0xFFFFFFFFC0000000)


@njit(**_INLINE)
def _cbrt_positive(a):
    """cbrt(a), a > 0 finite and normal: s_cbrt.c inline and branch-free (libm's ``cbrt`` is
    a call per element, which keeps the particle loop from vectorising); error < 0.667 ulp.
    smcjax's ``smcjax._sim.cube_root.cbrt`` is the same arithmetic."""
    p0, p1, p2, p3, p4 = _CBRT_P
    high = (_float_bits(a) >> _U32) & _HIGH_MASK
    t = _bits_float((((high * _THIRD) >> _U33) + _CBRT_B1) << _U32)
    r = (t * t) * (t / a)
    t = t * ((p0 + r * (p1 + r * p2)) + ((r * r) * r) * (p3 + r * p4))
    t = _bits_float((_float_bits(t) + _ROUND_23) & _KEEP_23)
    r = a / (t * t)
    r = (r - t) / ((t + t) + r)
    return t + t * r


def _tank_kernel(law):
    """The conical tank in its volume, PI-SMC, inflow in [0, F_in_max], leak from leak_start.

    The true geometry and discharge are per rollout (the robust grid); the controller's model
    is ``model`` (R, H, discharge), the sensor its level read back as the model's volume.
    Gains and true parameters are (D, P) rows, so the particle loop reads them contiguously;
    the level's cube root is :func:`_cbrt_positive`, inline, so the loop vectorises.
    """

    @njit(**_INLINE)
    def level(V, R, H):
        return _cbrt_positive(3.0 * (H * H) * V / (math.pi * (R * R))) if V > 0.0 else 0.0

    @njit(**_INLINE)
    def rate(V, u, R, H, outflow):
        h = level(V, R, H)
        return u - outflow * (math.sqrt(h) if h > 0.0 else 0.0)

    @njit(**_INLINE)
    def control(g, p, V, integ, R, H, Rm, Hm, dism, f_max, r, rd, phi):
        seen = V * (((Rm / R) * (Rm / R)) * ((H / Hm) * (H / Hm)))
        h = level(seen, Rm, Hm)
        e = r - h
        target = law(g, p, e, 0.0, integ, rd, 0.0, phi)
        sq = math.sqrt(h) if h > 0.0 else 0.0
        u_raw = math.pi * (Rm * Rm) * (h * h) / (Hm * Hm) * target + dism * sq
        u = 0.0 if u_raw < 0.0 else (f_max if u_raw > f_max else u_raw)
        return u, e, (0.0 if e * (u_raw - u) > 0.0 else e)

    @njit(**_JIT)
    def kernel(g, true_p, model, h0, sig, leak_open, leak, dt, phi, w_tv, blowup):
        n = g.shape[0]
        gr = np.ascontiguousarray(g.T)
        pr = np.ascontiguousarray(true_p.T)
        R, H, dis, fmax = pr[0], pr[1], pr[2], pr[3]
        Rm, Hm, dism = model[0], model[1], model[2]
        vol = np.empty(n)
        for p in range(n):
            vol[p] = math.pi * R[p] ** 2 * h0**3 / (3.0 * H[p] ** 2)
        integ = np.zeros(n)
        ise = np.zeros(n)
        tv = np.zeros(n)
        u_prev = np.zeros(n)
        alive = np.ones(n)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = leak_open.shape[0]
        for step in range(n_steps):
            r, rd = sig[step, 0], sig[step, 1]
            la, lb, lc = leak_open[step, 0], leak_open[step, 1], leak_open[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            tv_on = 0.0 if step == 0 else 1.0
            for p in range(n):
                V, yi, live = vol[p], integ[p], alive[p]
                Rp, Hp, dp, fp = R[p], H[p], dis[p], fmax[p]
                u, e, irate = control(gr, p, V, yi, Rp, Hp, Rm, Hm, dism, fp, r, rd, phi)
                ise[p] += live * (weight * e * e)
                tv[p] += live * (tv_on * abs(u - u_prev[p]))
                u_prev[p] = u
                k1 = rate(V, u, Rp, Hp, dp + la * leak)
                k2 = rate(V + half * k1, u, Rp, Hp, dp + lb * leak)
                k3 = rate(V + half * k2, u, Rp, Hp, dp + lb * leak)
                k4 = rate(V + dt * k3, u, Rp, Hp, dp + lc * leak)
                new = V + dt6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                ok = (live > 0.0) & (abs(new) <= blowup) & (abs(yi) <= blowup)
                alive[p] = 1.0 if ok else 0.0
                vol[p] = new if ok else V
                integ[p] = yi + dt * irate if ok else yi
        costs = np.empty(n)
        r, rd = sig[n_steps, 0], sig[n_steps, 1]
        for p in range(n):
            u, e, _ = control(
                gr, p, vol[p], integ[p], R[p], H[p], Rm, Hm, dism, fmax[p], r, rd, phi
            )
            total = ise[p] + 0.5 * dt * e * e + w_tv * (tv[p] + abs(u - u_prev[p]))
            costs[p] = total if (alive[p] > 0.0 and math.isfinite(total)) else np.inf
        return costs

    return kernel


@njit(**_INLINE)
def _pi_smc_rows(g, p, e, de, integ, rd, rdd, phi):
    """``_pi_smc`` on (D, P) gain rows."""
    kp, ki, kk, ksc = g[0, p], g[1, p], g[2, p], g[3, p]
    s = kp * e + ki * integ
    law = -kk * s - ksc * math.sqrt(abs(s)) * _sat(s / phi)
    return rd + (ki * e - law) / kp


def _continuous_kernel(law, terms, floor=False):
    """A normal-form plant x1' = x2, x2' = F + G u + d, ``terms(x1, x2, pm) -> (F, G)``, under
    a law evaluated at every RK4 stage; ``pm[-1]`` is the plant's g_min (0: G never vanishes).
    With ``floor`` the plant's input is u >= 0 (the levitation coil's i^2) besides |u| <=
    u_limit.
    """

    @njit(**_INLINE)
    def field(g, p, x1, x2, integ, r, rd, rdd, d, pm, phi, u_lim):
        e = r - x1
        de = rd - x2
        target, rate, flip = law(g, p, e, de, integ, rdd, phi)
        f, gain = terms(x1, x2, pm)
        g_min = pm[pm.shape[0] - 1]
        reg = (g_min if gain >= 0.0 else -g_min) if abs(gain) < g_min else gain
        u_raw = (target - f) / reg
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        if floor:
            u = 0.0 if u < 0.0 else u
        direction = flip if gain >= 0.0 else -flip
        rate = 0.0 if direction * rate * (u_raw - u) > 0.0 else rate
        return x2, f + gain * u + d, rate, e

    @njit(**_JIT)
    def kernel(g, x0, start, sig, stage_sig, dist, pm, dt, phi, u_lim, blowup):
        n = g.shape[1]
        x1 = np.full(n, x0[0])
        x2 = np.full(n, x0[1])
        integ = start.copy()
        ise = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            ra, rda, rdda = sig[step, 0], sig[step, 1], sig[step, 2]
            rb, rdb, rddb = stage_sig[step, 0], stage_sig[step, 1], stage_sig[step, 2]
            rc, rdc, rddc = sig[step + 1, 0], sig[step + 1, 1], sig[step + 1, 2]
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y1, y2, yi = x1[p], x2[p], integ[p]
                k1a, k1b, k1c, e = field(g, p, y1, y2, yi, ra, rda, rdda, da, pm, phi, u_lim)
                k2a, k2b, k2c, _ = field(
                    g, p, y1 + half * k1a, y2 + half * k1b, yi + half * k1c,
                    rb, rdb, rddb, db, pm, phi, u_lim,
                )  # fmt: skip
                k3a, k3b, k3c, _ = field(
                    g, p, y1 + half * k2a, y2 + half * k2b, yi + half * k2c,
                    rb, rdb, rddb, db, pm, phi, u_lim,
                )  # fmt: skip
                k4a, k4b, k4c, _ = field(
                    g, p, y1 + dt * k3a, y2 + dt * k3b, yi + dt * k3c,
                    rc, rdc, rddc, dc, pm, phi, u_lim,
                )  # fmt: skip
                n1 = y1 + dt6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
                n2 = y2 + dt6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
                ni = yi + dt6 * (k1c + 2.0 * k2c + 2.0 * k3c + k4c)
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                ok = ok_before & (abs(n1) <= blowup) & (abs(n2) <= blowup) & (abs(ni) <= blowup)
                alive[p] = ok
                x1[p] = n1 if ok else y1
                x2[p] = n2 if ok else y2
                integ[p] = ni if ok else yi
        costs = np.empty(n)
        r = sig[n_steps, 0]
        for p in range(n):
            e = r - x1[p]
            total = ise[p] + 0.5 * dt * e * e
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return kernel


def _continuous_cost(doc: dict, gains_matrix, n_steps: int, dt: float):
    """The cost function of a continuous scenario on a normal-form plant."""
    sim, ctl = doc["simulation"], doc["controller"]
    plant = doc["plant"]["name"]
    params = dict(doc["plant"].get("params", {}))
    if plant == "van_der_pol":
        p = {**VAN_DER_POL_DEFAULTS, **params}
        pm = np.array([p["a"], p["mu"], p["b"], 0.0])
        terms = _van_der_pol_terms
    elif plant in ("dc_motor:plant", "dc_motor"):
        p = {**DC_MOTOR_DEFAULTS, **params}
        damping = p["b"] / p["J"] + p["K"] ** 2 / (p["J"] * p["R"])
        pm = np.array([damping, p["mgl"] / p["J"], p["K"] / (p["J"] * p["R"]), 0.0])
        terms = _dc_motor_terms
    elif plant == "double_integrator":
        p = {"m": 1.0, **params}
        pm = np.array([1.0 / p["m"], 0.0])
        terms = _double_integrator_terms
    elif plant == "magnetic_levitation":
        p = {**LEVITATION_DEFAULTS, **params}
        pm = np.array([p["c"] / p["m"], p["a"], p["b"] / p["m"], p["g"], 0.0])
        terms = _levitation_terms
    else:
        raise ValueError(f"no continuous kernel for plant {plant!r}")
    floor = plant == "magnetic_levitation"
    two_states = ctl["name"] == "adaptive_super_twisting"
    if ctl["name"] not in _CONTINUOUS_LAWS and not two_states:
        raise ValueError(f"no continuous kernel for controller {ctl['name']!r}")
    # Every example of a law with a switching function names it (quasi_continuous has none).
    switching = ctl.get("switching", "sign")
    if two_states:
        kernel = _kernel(
            ("continuous2", plant, ctl["name"], switching),
            lambda: _continuous_kernel2(_adaptive_super_twisting_law(_switch(switching)), terms),
        )
    else:
        kernel = _kernel(
            ("continuous", plant, ctl["name"], switching),
            lambda: _continuous_kernel(
                _CONTINUOUS_LAWS[ctl["name"]](_switch(switching)), terms, floor
            ),
        )
    grid = np.arange(n_steps + 1) * dt
    stages = _stage_times(n_steps, dt)
    sig = np.ascontiguousarray(_reference(doc.get("reference", {}), grid))
    stage_sig = np.ascontiguousarray(_reference(doc.get("reference", {}), stages[:, 1]))
    dist = np.ascontiguousarray(_disturbance(doc.get("disturbance", {}), stages))
    x0 = np.asarray(sim["x0"], dtype=float)
    phi = float(ctl.get("boundary", 0.05))
    u_lim = float(ctl.get("u_limit", math.inf))

    def cost(vectors):
        # Gains as (D, P) rows: each gain's particles contiguous, for vector loads.
        gains = np.ascontiguousarray(gains_matrix(vectors).T)
        if two_states:
            # v(0) = 0, alpha(0) = alpha_m.
            v0, a0 = np.zeros(gains.shape[1]), np.ascontiguousarray(gains[4])
            return kernel(gains, x0, v0, a0, sig, stage_sig, dist, pm, dt, phi, u_lim, BLOWUP)
        start = _continuous_start(ctl["name"], gains, x0, sig[0])
        return kernel(gains, x0, start, sig, stage_sig, dist, pm, dt, phi, u_lim, BLOWUP)

    return cost


def _continuous_kernel2(law, terms):
    """:func:`_continuous_kernel` for a law with two states (adaptive super-twisting's v and
    gain), each with its own conditional integration."""

    @njit(**_INLINE)
    def field(g, p, x1, x2, v, gain, r, rd, rdd, d, pm, phi, u_lim):
        e = r - x1
        de = rd - x2
        target, rate_v, flip_v, rate_a, flip_a = law(g, p, e, de, v, gain, rdd, phi)
        f, b = terms(x1, x2, pm)
        g_min = pm[pm.shape[0] - 1]
        reg = (g_min if b >= 0.0 else -g_min) if abs(b) < g_min else b
        u_raw = (target - f) / reg
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        dir_v = flip_v if b >= 0.0 else -flip_v
        dir_a = flip_a if b >= 0.0 else -flip_a
        rate_v = 0.0 if dir_v * rate_v * (u_raw - u) > 0.0 else rate_v
        rate_a = 0.0 if dir_a * rate_a * (u_raw - u) > 0.0 else rate_a
        return x2, f + b * u + d, rate_v, rate_a, e

    @njit(**_JIT)
    def kernel(g, x0, v0, a0, sig, stage_sig, dist, pm, dt, phi, u_lim, blowup):
        n = g.shape[1]
        x1 = np.full(n, x0[0])
        x2 = np.full(n, x0[1])
        vs = v0.copy()
        gs = a0.copy()
        ise = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            ra, rda, rdda = sig[step, 0], sig[step, 1], sig[step, 2]
            rb, rdb, rddb = stage_sig[step, 0], stage_sig[step, 1], stage_sig[step, 2]
            rc, rdc, rddc = sig[step + 1, 0], sig[step + 1, 1], sig[step + 1, 2]
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y1, y2, yv, ya = x1[p], x2[p], vs[p], gs[p]
                k1a, k1b, k1v, k1g, e = field(
                    g, p, y1, y2, yv, ya, ra, rda, rdda, da, pm, phi, u_lim
                )
                k2a, k2b, k2v, k2g, _ = field(
                    g, p, y1 + half * k1a, y2 + half * k1b, yv + half * k1v, ya + half * k1g,
                    rb, rdb, rddb, db, pm, phi, u_lim,
                )  # fmt: skip
                k3a, k3b, k3v, k3g, _ = field(
                    g, p, y1 + half * k2a, y2 + half * k2b, yv + half * k2v, ya + half * k2g,
                    rb, rdb, rddb, db, pm, phi, u_lim,
                )  # fmt: skip
                k4a, k4b, k4v, k4g, _ = field(
                    g, p, y1 + dt * k3a, y2 + dt * k3b, yv + dt * k3v, ya + dt * k3g,
                    rc, rdc, rddc, dc, pm, phi, u_lim,
                )  # fmt: skip
                n1 = y1 + dt6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
                n2 = y2 + dt6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
                nv = yv + dt6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
                ng = ya + dt6 * (k1g + 2.0 * k2g + 2.0 * k3g + k4g)
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                ok = (
                    ok_before
                    & (abs(n1) <= blowup)
                    & (abs(n2) <= blowup)
                    & (abs(nv) <= blowup)
                    & (abs(ng) <= blowup)
                )
                alive[p] = ok
                x1[p] = n1 if ok else y1
                x2[p] = n2 if ok else y2
                vs[p] = nv if ok else yv
                gs[p] = ng if ok else ya
        costs = np.empty(n)
        r = sig[n_steps, 0]
        for p in range(n):
            e = r - x1[p]
            total = ise[p] + 0.5 * dt * e * e
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return kernel


# Laws of the sampled normal-form kernels: y''* from (e, e') at the sample and r''.


def _implicit_smc_law(explicit: bool):
    """``smc`` with sign, its switching term explicit (sign(s_k)) or implicit
    (sat((1 - k T) s_k / (eps T)), the implicit Euler of the set-valued sign)."""

    @njit(**_INLINE)
    def law(g, p, e, de, rdd, ts):
        lam, kk, eps = g[0, p], g[1, p], g[2, p]
        s = de + lam * e
        if explicit:
            sigma = _sign(s)
        else:
            predicted = s + ts * (-kk * s)
            scale = max(abs(predicted), ts * eps)
            sigma = predicted / scale if scale > 0.0 else 0.0
        return rdd + lam * de + (eps * sigma + kk * s)

    return law


def _discrete_smc_law(explicit: bool):
    """Gao's reaching law with the ZOH's factor 1/(1 + lam T/2) on the demand."""

    @njit(**_INLINE)
    def law(g, p, e, de, rdd, ts):
        lam, qq, eps = g[0, p], g[1, p], g[2, p]
        s = de + lam * e
        if explicit:
            sigma = _sign(s)
        else:
            predicted = s + ts * (-qq * s)
            scale = max(abs(predicted), ts * eps)
            sigma = predicted / scale if scale > 0.0 else 0.0
        return rdd + (lam * de + (eps * sigma + qq * s)) / (1.0 + 0.5 * lam * ts)

    return law


_SAMPLED_LAWS = {"smc": _implicit_smc_law, "discrete_smc": _discrete_smc_law}


def _sampled_kernel(law, terms):
    """A normal-form plant under a stateless law read at the samples t_k = k T and held over
    the m = T/dt RK4 substeps between them (smcjax's sampled mode); the ISE over the dt grid."""

    @njit(**_INLINE)
    def held(x1, x2, u, d, pm):
        f, b = terms(x1, x2, pm)
        return x2, f + b * u + d

    @njit(**_JIT)
    def kernel(g, x0, sample_sig, grid_r, dist, pm, dt, ts, m, u_lim, blowup):
        n = g.shape[1]
        x1 = np.full(n, x0[0])
        x2 = np.full(n, x0[1])
        u = np.zeros(n)
        ise = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_samples = sample_sig.shape[0] - 1
        g_min = pm[pm.shape[0] - 1]
        for k in range(n_samples):
            r, rd, rdd = sample_sig[k, 0], sample_sig[k, 1], sample_sig[k, 2]
            for p in range(n):
                y1, y2 = x1[p], x2[p]
                target = law(g, p, r - y1, rd - y2, rdd, ts)
                f, b = terms(y1, y2, pm)
                reg = (g_min if b >= 0.0 else -g_min) if abs(b) < g_min else b
                u_raw = (target - f) / reg
                u[p] = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
            # The m substeps with u held: the particle loop innermost, as the other kernels.
            for j in range(m):
                step = k * m + j
                da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
                rj = grid_r[step]
                weight = 0.5 * dt if step == 0 else dt
                for p in range(n):
                    y1, y2, up = x1[p], x2[p], u[p]
                    e = rj - y1
                    ok_before = alive[p]
                    ise[p] += weight * e * e if ok_before else 0.0
                    k1a, k1b = held(y1, y2, up, da, pm)
                    k2a, k2b = held(y1 + half * k1a, y2 + half * k1b, up, db, pm)
                    k3a, k3b = held(y1 + half * k2a, y2 + half * k2b, up, db, pm)
                    k4a, k4b = held(y1 + dt * k3a, y2 + dt * k3b, up, dc, pm)
                    n1 = y1 + dt6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
                    n2 = y2 + dt6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
                    ok = ok_before & (abs(n1) <= blowup) & (abs(n2) <= blowup)
                    alive[p] = ok
                    x1[p] = n1 if ok else y1
                    x2[p] = n2 if ok else y2
        costs = np.empty(n)
        r = grid_r[grid_r.shape[0] - 1]
        for p in range(n):
            e = r - x1[p]
            total = ise[p] + 0.5 * dt * e * e
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return kernel


def _normal_form_plant(doc: dict):
    """``(terms, pm)`` of a normal-form plant (Van der Pol, the DC motor)."""
    plant = doc["plant"]["name"]
    params = dict(doc["plant"].get("params", {}))
    if plant == "van_der_pol":
        p = {**VAN_DER_POL_DEFAULTS, **params}
        return _van_der_pol_terms, np.array([p["a"], p["mu"], p["b"], 0.0])
    if plant in ("dc_motor:plant", "dc_motor"):
        p = {**DC_MOTOR_DEFAULTS, **params}
        damping = p["b"] / p["J"] + p["K"] ** 2 / (p["J"] * p["R"])
        pm = np.array([damping, p["mgl"] / p["J"], p["K"] / (p["J"] * p["R"]), 0.0])
        return _dc_motor_terms, pm
    raise ValueError(f"no normal-form kernel for plant {plant!r}")


def _sampled_normal_form_cost(doc: dict, gains_matrix, n_steps: int, dt: float):
    """The cost function of a sampled scenario on a normal-form plant under a stateless
    sign-type law (``smc`` explicit or implicit, ``discrete_smc``)."""
    sim, ctl = doc["simulation"], doc["controller"]
    if ctl["name"] not in _SAMPLED_LAWS or ctl.get("switching") != "sign":
        raise ValueError(f"no sampled normal-form kernel for {ctl['name']!r}")
    terms, pm = _normal_form_plant(doc)
    explicit = ctl.get("discretisation", "explicit") == "explicit"
    kernel = _kernel(
        ("sampled", doc["plant"]["name"], ctl["name"], explicit),
        lambda: _sampled_kernel(_SAMPLED_LAWS[ctl["name"]](explicit), terms),
    )
    ts = float(sim["sample_time"])
    m = int(round(ts / dt))
    n_samples = n_steps // m
    # The samples' times k T and the grid's n dt, formed as the rollout forms them.
    sample_sig = np.ascontiguousarray(
        _reference(doc.get("reference", {}), np.arange(n_samples + 1) * ts)
    )
    grid_r = np.ascontiguousarray(
        _reference(doc.get("reference", {}), np.arange(n_steps + 1) * dt)[:, 0]
    )
    dist = np.ascontiguousarray(
        _disturbance(doc.get("disturbance", {}), _stage_times(n_steps, dt))
    )
    x0 = np.asarray(sim["x0"], dtype=float)
    u_lim = float(ctl.get("u_limit", math.inf))

    def cost(vectors):
        gains = np.ascontiguousarray(gains_matrix(vectors).T)
        return kernel(gains, x0, sample_sig, grid_r, dist, pm, dt, ts, m, u_lim, BLOWUP)

    return cost


@njit(**_INLINE)
def _hosm3(g, p, e0, e1, e2, rddd):
    """hosm on relative degree 3: e^(3)* = -k Psi_(2,3)(e, e'/lam, e''/lam^2), betas (1, 2)."""
    k, lam = g[0, p], g[1, p]
    s0, s1, s2 = e0 / 1.0, e1 / lam, e2 / (lam * lam)
    size = abs(s0)
    term = size ** (2.0 / 3.0) if size > 0.0 else 0.0
    ratio = _sign(s0)
    size = abs(s1) + term
    ratio = (s1 + term * ratio) / size if size > 0.0 else 0.0
    term = 2.0 * (math.sqrt(size) if size > 0.0 else 0.0)
    size = abs(s2) + term
    ratio = (s2 + term * ratio) / size if size > 0.0 else 0.0
    return rddd - (-k * ratio)


def _dc_motor_lag_kernel(law, continuous: bool):
    """The DC motor with current lag in its normal form (theta, omega, a = omega'), integrated
    by RK4, the law reading (theta, omega, a): at every RK4 stage from the stage's state and
    time (``continuous``), or sampled with sample_time = dt, u = clip(u_raw) held over
    [t_n, t_n + dt]. theta^(3) = F + G u + d with F = -damping a - velocity omega
    - tilt sin(theta) - gravity cos(theta) omega; pm = (K/J, b/J, mgl/J, R/L + b/J,
    (R b + K^2)/(J L), R mgl/(L J), K/(J L)), the ratios ``DCMotorLag.prepare`` forms once
    per rollout."""

    @njit(**_INLINE)
    def terms(th, om, acc, pm):
        f = -pm[3] * acc - pm[4] * om - pm[5] * math.sin(th) - pm[2] * math.cos(th) * om
        return f, pm[6]

    @njit(**_INLINE)
    def control(g, p, th, om, acc, r, rd, rdd, rddd, pm, u_lim):
        e = r - th
        target = law(g, p, e, rd - om, rdd - acc, rddd)
        f, gain = terms(th, om, acc, pm)
        u_raw = (target - f) / gain
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        return u, e, f + gain * u

    @njit(**_JIT)
    def continuous_kernel(g, x0, sig, stage_sig, dist, pm, dt, u_lim, blowup):
        n = g.shape[1]
        th = np.full(n, x0[0])
        om = np.full(n, x0[1])
        acc = np.full(n, x0[2])
        ise = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            ra, rda, rdda, rddda = sig[step, 0], sig[step, 1], sig[step, 2], sig[step, 3]
            rb, rdb, rddb = stage_sig[step, 0], stage_sig[step, 1], stage_sig[step, 2]
            rdddb = stage_sig[step, 3]
            rc, rdc, rddc = sig[step + 1, 0], sig[step + 1, 1], sig[step + 1, 2]
            rdddc = sig[step + 1, 3]
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y0, y1, y2 = th[p], om[p], acc[p]
                _, e, j1 = control(g, p, y0, y1, y2, ra, rda, rdda, rddda, pm, u_lim)
                q0, q1, q2 = y0 + half * y1, y1 + half * y2, y2 + half * (j1 + da)
                _, _, j2 = control(g, p, q0, q1, q2, rb, rdb, rddb, rdddb, pm, u_lim)
                r0, r1, r2 = y0 + half * q1, y1 + half * q2, y2 + half * (j2 + db)
                _, _, j3 = control(g, p, r0, r1, r2, rb, rdb, rddb, rdddb, pm, u_lim)
                s0, s1, s2 = y0 + dt * r1, y1 + dt * r2, y2 + dt * (j3 + db)
                _, _, j4 = control(g, p, s0, s1, s2, rc, rdc, rddc, rdddc, pm, u_lim)
                n0 = y0 + dt6 * (y1 + 2.0 * q1 + 2.0 * r1 + s1)
                n1 = y1 + dt6 * (y2 + 2.0 * q2 + 2.0 * r2 + s2)
                n2 = y2 + dt6 * ((j1 + da) + 2.0 * (j2 + db) + 2.0 * (j3 + db) + (j4 + dc))
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                ok = ok_before & (abs(n0) <= blowup) & (abs(n1) <= blowup) & (abs(n2) <= blowup)
                alive[p] = ok
                th[p] = n0 if ok else y0
                om[p] = n1 if ok else y1
                acc[p] = n2 if ok else y2
        costs = np.empty(n)
        r = sig[n_steps, 0]
        for p in range(n):
            e = r - th[p]
            total = ise[p] + 0.5 * dt * e * e
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    @njit(**_JIT)
    def kernel(g, x0, sig, dist, pm, dt, u_lim, w_tv, blowup):
        n = g.shape[1]
        th = np.full(n, x0[0])
        om = np.full(n, x0[1])
        acc = np.full(n, x0[2])
        ise = np.zeros(n)
        tv = np.zeros(n)
        u_prev = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            r, rd, rdd, rddd = sig[step, 0], sig[step, 1], sig[step, 2], sig[step, 3]
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y0, y1, y2 = th[p], om[p], acc[p]
                u, e, j1 = control(g, p, y0, y1, y2, r, rd, rdd, rddd, pm, u_lim)
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                change = abs(u - u_prev[p]) if step > 0 else 0.0
                tv[p] += change if ok_before else 0.0
                u_prev[p] = u
                q0, q1, q2 = y0 + half * y1, y1 + half * y2, y2 + half * (j1 + da)
                f, gain = terms(q0, q1, q2, pm)
                j2 = f + gain * u
                r0, r1, r2 = y0 + half * q1, y1 + half * q2, y2 + half * (j2 + db)
                f, gain = terms(r0, r1, r2, pm)
                j3 = f + gain * u
                s0, s1, s2 = y0 + dt * r1, y1 + dt * r2, y2 + dt * (j3 + db)
                f, gain = terms(s0, s1, s2, pm)
                j4 = f + gain * u
                n0 = y0 + dt6 * (y1 + 2.0 * q1 + 2.0 * r1 + s1)
                n1 = y1 + dt6 * (y2 + 2.0 * q2 + 2.0 * r2 + s2)
                n2 = y2 + dt6 * ((j1 + da) + 2.0 * (j2 + db) + 2.0 * (j3 + db) + (j4 + dc))
                ok = ok_before & (abs(n0) <= blowup) & (abs(n1) <= blowup) & (abs(n2) <= blowup)
                alive[p] = ok
                th[p] = n0 if ok else y0
                om[p] = n1 if ok else y1
                acc[p] = n2 if ok else y2
        costs = np.empty(n)
        r, rd, rdd, rddd = sig[n_steps, 0], sig[n_steps, 1], sig[n_steps, 2], sig[n_steps, 3]
        for p in range(n):
            u, e, _ = control(g, p, th[p], om[p], acc[p], r, rd, rdd, rddd, pm, u_lim)
            total = ise[p] + 0.5 * dt * e * e + w_tv * (tv[p] + abs(u - u_prev[p]))
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return continuous_kernel if continuous else kernel


@njit(**_INLINE)
def _hosm4(g, p, e0, e1, e2, e3, r4):
    """hosm on relative degree 4: e^(4)* = -k Psi_(3,4)(e, e'/lam, e''/lam^2, e^(3)/lam^3),
    betas (0.5, 1, 3)."""
    k, lam = g[0, p], g[1, p]
    s1, s2, s3 = e1 / lam, e2 / (lam * lam), e3 / (lam * lam * lam)
    size = abs(e0)
    ratio = _sign(e0)
    term = 0.5 * (size**0.75 if size > 0.0 else 0.0)
    size = abs(s1) + term
    ratio = (s1 + term * ratio) / size if size > 0.0 else 0.0
    term = 1.0 * (size ** (2.0 / 3.0) if size > 0.0 else 0.0)
    size = abs(s2) + term
    ratio = (s2 + term * ratio) / size if size > 0.0 else 0.0
    term = 3.0 * (math.sqrt(size) if size > 0.0 else 0.0)
    size = abs(s3) + term
    ratio = (s3 + term * ratio) / size if size > 0.0 else 0.0
    return r4 - (-k * ratio)


def _ball_and_beam_kernel():
    """The ball and beam (r, v, theta, omega), r'' = B (r omega^2 - g sin theta),
    theta'' = u + d / G_reg, under hosm at every RK4 stage on the approximate model
    r'''' = B g sin(theta) omega^2 - B g cos(theta) u; pm = (B g, B, g, g_min)."""

    @njit(**_INLINE)
    def field(g, p, r, v, th, om, ref, t, d, pm, u_lim):
        sn, cs = math.sin(th), math.cos(th)
        bg = pm[0]
        e0 = ref[t, 0] - r
        e1 = ref[t, 1] - v
        e2 = ref[t, 2] + bg * sn
        e3 = ref[t, 3] + bg * cs * om
        target = _hosm4(g, p, e0, e1, e2, e3, ref[t, 4])
        f, gain = bg * sn * om * om, -bg * cs
        g_min = pm[3]
        reg = (g_min if gain >= 0.0 else -g_min) if abs(gain) < g_min else gain
        u_raw = (target - f) / reg
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        return v, pm[1] * (r * om * om - pm[2] * sn), om, u + d / reg, e0

    @njit(**_JIT)
    def kernel(g, x0, sig, stage_sig, dist, pm, dt, u_lim, blowup):
        n = g.shape[1]
        xr = np.full(n, x0[0])
        xv = np.full(n, x0[1])
        xt = np.full(n, x0[2])
        xo = np.full(n, x0[3])
        ise = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y0, y1, y2, y3 = xr[p], xv[p], xt[p], xo[p]
                a0, a1, a2, a3, e = field(g, p, y0, y1, y2, y3, sig, step, da, pm, u_lim)
                b0, b1, b2, b3, _ = field(
                    g, p, y0 + half * a0, y1 + half * a1, y2 + half * a2, y3 + half * a3,
                    stage_sig, step, db, pm, u_lim,
                )  # fmt: skip
                c0, c1, c2, c3, _ = field(
                    g, p, y0 + half * b0, y1 + half * b1, y2 + half * b2, y3 + half * b3,
                    stage_sig, step, db, pm, u_lim,
                )  # fmt: skip
                d0, d1, d2, d3, _ = field(
                    g, p, y0 + dt * c0, y1 + dt * c1, y2 + dt * c2, y3 + dt * c3,
                    sig, step + 1, dc, pm, u_lim,
                )  # fmt: skip
                n0 = y0 + dt6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
                n1 = y1 + dt6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                n2 = y2 + dt6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
                n3 = y3 + dt6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                ok = ok_before & (abs(n0) <= blowup) & (abs(n1) <= blowup)
                ok = ok & (abs(n2) <= blowup) & (abs(n3) <= blowup)
                alive[p] = ok
                xr[p] = n0 if ok else y0
                xv[p] = n1 if ok else y1
                xt[p] = n2 if ok else y2
                xo[p] = n3 if ok else y3
        costs = np.empty(n)
        r = sig[n_steps, 0]
        for p in range(n):
            e = r - xr[p]
            total = ise[p] + 0.5 * dt * e * e
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return kernel


def _ball_and_beam_cost(doc: dict, gains_matrix, n_steps: int, dt: float):
    """The cost function of a continuous scenario on ball_and_beam under hosm."""
    sim, ctl = doc["simulation"], doc["controller"]
    if ctl["name"] != "hosm" or sim.get("mode", "continuous") != "continuous":
        raise ValueError("the ball_and_beam kernel models hosm, continuous")
    if doc["tuning"].get("weights"):
        raise ValueError("the continuous kernels compute the nominal ISE only")
    p = {**BALL_AND_BEAM_DEFAULTS, **dict(doc["plant"].get("params", {}))}
    pm = np.array([p["B"] * p["g"], p["B"], p["g"], p["g_min"]])
    kernel = _kernel(("ball_and_beam", "hosm"), _ball_and_beam_kernel)
    grid = np.arange(n_steps + 1) * dt
    reference = doc.get("reference", {})
    sig = np.ascontiguousarray(_reference(reference, grid, order=4))
    stages = _stage_times(n_steps, dt)
    stage_sig = np.ascontiguousarray(_reference(reference, stages[:, 1], order=4))
    dist = np.ascontiguousarray(_disturbance(doc.get("disturbance", {}), stages))
    x0 = np.asarray(sim["x0"], dtype=float)
    u_lim = float(ctl.get("u_limit", math.inf))

    def cost(vectors):
        gains = np.ascontiguousarray(gains_matrix(vectors).T)
        return kernel(gains, x0, sig, stage_sig, dist, pm, dt, u_lim, BLOWUP)

    return cost


def _crane_kernel(sw):
    """The overhead crane (x, v, theta, omega) under hierarchical_smc at every RK4 stage:
    x'' = f1 + b1 F, theta'' = f2 + b2 F, D = M + m sin^2(theta), the force F = u + D d;
    S = a (e1' + c1 e1) + (e2' + c2 e2), e2 = -theta; pm = (M, m, l, g)."""

    @njit(**_INLINE)
    def field(g, p, x, v, th, om, ref, t, d, pm, phi, u_lim):
        c1, c2, a, k, eta = g[0, p], g[1, p], g[2, p], g[3, p], g[4, p]
        big, small, length, grav = pm[0], pm[1], pm[2], pm[3]
        sn, cs = math.sin(th), math.cos(th)
        inv = 1.0 / (big + small * sn * sn)
        f1 = small * sn * (length * om * om + grav * cs) * inv
        f2 = -sn * (small * length * om * om * cs + (big + small) * grav) * inv / length
        b1, b2 = inv, -cs * inv / length
        e1, de1 = ref[t, 0] - x, ref[t, 1] - v
        s_all = a * (de1 + c1 * e1) + (-om + c2 * -th)
        drift = a * (ref[t, 2] + c1 * de1 - f1) + c2 * -om - f2
        u_raw = (drift + k * s_all + eta * sw(s_all, phi)) / (a * b1 + b2)
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        force = u + d / b1
        return v, f1 + b1 * force, om, f2 + b2 * force, e1

    @njit(**_JIT)
    def kernel(g, x0, sig, stage_sig, dist, pm, dt, phi, u_lim, blowup):
        n = g.shape[1]
        xx = np.full(n, x0[0])
        xv = np.full(n, x0[1])
        xt = np.full(n, x0[2])
        xo = np.full(n, x0[3])
        ise = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        n_steps = dist.shape[0]
        for step in range(n_steps):
            da, db, dc = dist[step, 0], dist[step, 1], dist[step, 2]
            weight = 0.5 * dt if step == 0 else dt
            for p in range(n):
                y0, y1, y2, y3 = xx[p], xv[p], xt[p], xo[p]
                a0, a1, a2, a3, e = field(g, p, y0, y1, y2, y3, sig, step, da, pm, phi, u_lim)
                b0, b1, b2, b3, _ = field(
                    g, p, y0 + half * a0, y1 + half * a1, y2 + half * a2, y3 + half * a3,
                    stage_sig, step, db, pm, phi, u_lim,
                )  # fmt: skip
                c0, c1, c2, c3, _ = field(
                    g, p, y0 + half * b0, y1 + half * b1, y2 + half * b2, y3 + half * b3,
                    stage_sig, step, db, pm, phi, u_lim,
                )  # fmt: skip
                d0, d1, d2, d3, _ = field(
                    g, p, y0 + dt * c0, y1 + dt * c1, y2 + dt * c2, y3 + dt * c3,
                    sig, step + 1, dc, pm, phi, u_lim,
                )  # fmt: skip
                n0 = y0 + dt6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
                n1 = y1 + dt6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                n2 = y2 + dt6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
                n3 = y3 + dt6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
                ok_before = alive[p]
                ise[p] += weight * e * e if ok_before else 0.0
                ok = ok_before & (abs(n0) <= blowup) & (abs(n1) <= blowup)
                ok = ok & (abs(n2) <= blowup) & (abs(n3) <= blowup)
                alive[p] = ok
                xx[p] = n0 if ok else y0
                xv[p] = n1 if ok else y1
                xt[p] = n2 if ok else y2
                xo[p] = n3 if ok else y3
        costs = np.empty(n)
        r = sig[n_steps, 0]
        for p in range(n):
            e = r - xx[p]
            total = ise[p] + 0.5 * dt * e * e
            costs[p] = total if (alive[p] and math.isfinite(total)) else np.inf
        return costs

    return kernel


def _crane_cost(doc: dict, gains_matrix, n_steps: int, dt: float):
    """The cost function of a continuous scenario on overhead_crane under hierarchical_smc."""
    sim, ctl = doc["simulation"], doc["controller"]
    if ctl["name"] != "hierarchical_smc" or sim.get("mode", "continuous") != "continuous":
        raise ValueError("the overhead_crane kernel models hierarchical_smc, continuous")
    if doc["tuning"].get("weights"):
        raise ValueError("the continuous kernels compute the nominal ISE only")
    p = {**CRANE_DEFAULTS, **dict(doc["plant"].get("params", {}))}
    pm = np.array([p["M"], p["m"], p["l"], p["g"]])
    switching = ctl.get("switching", "sat")
    kernel = _kernel(("overhead_crane", switching), lambda: _crane_kernel(_switch(switching)))
    grid = np.arange(n_steps + 1) * dt
    reference = doc.get("reference", {})
    sig = np.ascontiguousarray(_reference(reference, grid))
    stages = _stage_times(n_steps, dt)
    stage_sig = np.ascontiguousarray(_reference(reference, stages[:, 1]))
    dist = np.ascontiguousarray(_disturbance(doc.get("disturbance", {}), stages))
    x0 = np.asarray(sim["x0"], dtype=float)
    phi = float(ctl.get("boundary", 0.05))
    u_lim = float(ctl.get("u_limit", math.inf))

    def cost(vectors):
        gains = np.ascontiguousarray(gains_matrix(vectors).T)
        return kernel(gains, x0, sig, stage_sig, dist, pm, dt, phi, u_lim, BLOWUP)

    return cost


def _dc_motor_lag_cost(doc: dict, gains_matrix, n_steps: int, dt: float):
    """The cost function of a scenario on dc_motor_lag under hosm: continuous, or sampled
    with sample_time = dt."""
    sim, ctl = doc["simulation"], doc["controller"]
    continuous = sim.get("mode", "continuous") == "continuous"
    if ctl["name"] != "hosm" or not (continuous or float(sim["sample_time"]) == dt):
        raise ValueError("the dc_motor_lag kernel models hosm, continuous or sampled at dt")
    w_tv = float(doc["tuning"].get("weights", {}).get("chattering", 0.0))
    if continuous and w_tv:
        raise ValueError("the continuous kernels compute the nominal ISE only")
    p = {**DC_MOTOR_LAG_DEFAULTS, **dict(doc["plant"].get("params", {}))}
    J, b, K, R, L, mgl = (p[k] for k in ("J", "b", "K", "R", "L", "mgl"))
    pm = np.array(
        [K / J, b / J, mgl / J, R / L + b / J, (R * b + K**2) / (J * L), R * mgl / (L * J)]
        + [K / (J * L)]
    )
    kernel = _kernel(
        ("dc_motor_lag", "hosm", continuous),
        lambda: _dc_motor_lag_kernel(_hosm3, continuous),
    )
    grid = np.arange(n_steps + 1) * dt
    reference = doc.get("reference", {})
    sig = np.ascontiguousarray(_reference(reference, grid, order=3))
    stages = _stage_times(n_steps, dt)
    stage_sig = np.ascontiguousarray(_reference(reference, stages[:, 1], order=3))
    dist = np.ascontiguousarray(_disturbance(doc.get("disturbance", {}), stages))
    # x0 in display coordinates (theta, omega, i) to the normal form's a = omega'.
    theta0, omega0, current0 = (float(v) for v in sim["x0"])
    a0 = pm[0] * current0 - pm[1] * omega0 - pm[2] * math.sin(theta0)
    x0 = np.array([theta0, omega0, a0])
    u_lim = float(ctl.get("u_limit", math.inf))

    def cost(vectors):
        gains = np.ascontiguousarray(gains_matrix(vectors).T)
        if continuous:
            return kernel(gains, x0, sig, stage_sig, dist, pm, dt, u_lim, BLOWUP)
        return kernel(gains, x0, sig, dist, pm, dt, u_lim, w_tv, BLOWUP)

    return cost


# ---------------------------------------------------------------------------------------------
# Scenario files to kernels.
# ---------------------------------------------------------------------------------------------

_LAWS = {"pid_smc": _pid_smc, "pi_smc": _pi_smc}
_KERNELS: dict = {}


def _kernel(key, build):
    if key not in _KERNELS:
        _KERNELS[key] = build()
    return _KERNELS[key]


def _law(controller: dict):
    if controller["name"] == "pi_2smc_pd":
        return _pi_2smc_pd_law(float(controller.get("blend", 0.5)))
    return _LAWS[controller["name"]]


def load(path: str | Path) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


def gain_names(doc: dict) -> tuple:
    return tuple(doc["tuning"]["bounds"])


def scenario_kernel(doc: dict, robust_vary: dict | None = None):
    """``f(gains (P, D)) -> (P,)`` costs of an example scenario (``doc`` its TOML).

    ``robust_vary`` (the tank only): ``{parameter: fraction}``, the corners of the box the true
    plant's R, H, discharge and F_in_max take (the controller keeps the nominal values); the
    cost is then the worst over the corners, as ``[robust] aggregate = "worst"``.
    """
    sim, ctl = doc["simulation"], doc["controller"]
    if sim.get("solver", "rk4") != "rk4":
        raise ValueError("only RK4 scenarios have a kernel here")
    dt, t1 = float(sim["dt"]), float(sim["t1"])
    n_steps = int(round(t1 / dt))
    names = gain_names(doc)
    fixed = dict(ctl.get("gains", {}))
    order = _law_gain_order(ctl["name"])

    def gains_matrix(vectors):
        vectors = np.atleast_2d(np.asarray(vectors, dtype=float))
        full = np.empty((vectors.shape[0], len(order)))
        for j, name in enumerate(order):
            full[:, j] = vectors[:, names.index(name)] if name in names else fixed[name]
        return np.ascontiguousarray(full)

    extra = set(doc["tuning"].get("weights", {})) - {"chattering"}
    if doc["tuning"].get("objective", "ise") != "ise" or extra:
        raise ValueError("the kernels compute ISE + chattering weight only")
    if doc["plant"]["name"] == "dc_motor_lag":
        return _dc_motor_lag_cost(doc, gains_matrix, n_steps, dt)
    if doc["plant"]["name"] == "ball_and_beam":
        return _ball_and_beam_cost(doc, gains_matrix, n_steps, dt)
    if doc["plant"]["name"] == "overhead_crane":
        return _crane_cost(doc, gains_matrix, n_steps, dt)
    if sim.get("mode", "continuous") == "continuous":
        if robust_vary or doc["tuning"].get("weights"):
            raise ValueError("the continuous kernels compute the nominal ISE only")
        return _continuous_cost(doc, gains_matrix, n_steps, dt)
    if doc["plant"]["name"] in ("van_der_pol", "dc_motor:plant", "dc_motor"):
        if robust_vary or doc["tuning"].get("weights"):
            raise ValueError("the sampled normal-form kernels compute the nominal ISE only")
        return _sampled_normal_form_cost(doc, gains_matrix, n_steps, dt)
    if float(sim["sample_time"]) != dt:
        raise ValueError("the kernels hold u for one step (sample_time = dt)")
    if ctl.get("switching", "sat") != "sat" or float(ctl.get("alpha", 0.5)) != 0.5:
        raise ValueError("the kernels model sat switching with alpha = 0.5")
    phi = float(ctl.get("boundary", 0.05))
    w_tv = float(doc["tuning"].get("weights", {}).get("chattering", 0.0))
    grid = np.arange(n_steps + 1) * dt
    sig = np.ascontiguousarray(_reference(doc.get("reference", {}), grid))
    stages = _stage_times(n_steps, dt)
    plant = doc["plant"]["name"]
    params = dict(doc["plant"].get("params", {}))
    law = _law(ctl)
    x0 = np.asarray(sim["x0"], dtype=float)

    if plant in ("inverted_pendulum", "cart_pole"):
        if robust_vary:
            raise ValueError("the robust grid is modelled for the tank only")
        p = {**PENDULUM_DEFAULTS, **params}
        pm = np.array([p[k] for k in ("M", "m", "I", "l", "g", "b", "g_min")])
        dist = np.ascontiguousarray(_disturbance(doc.get("disturbance", {}), stages))
        cart = plant == "cart_pole"
        state = x0 if cart else np.array([0.0, 0.0, x0[0], x0[1]])
        kernel = _kernel(
            (plant, ctl["name"], ctl.get("blend")), lambda: _pendulum_kernel(law, cart)
        )
        u_lim = float(ctl.get("u_limit", math.inf))

        def cost(vectors):
            return kernel(
                gains_matrix(vectors), state, sig, dist, pm, dt, phi, u_lim, w_tv, BLOWUP
            )

        return cost

    if plant == "conical_tank":
        if (
            ctl.get("u_limit") is not None
            or doc.get("disturbance", {}).get("kind", "none") != "none"
        ):
            raise ValueError("the tank kernel models no u_limit and no disturbance")
        p = {**TANK_DEFAULTS, **params}
        nominal = np.array([p["R"], p["H"], p["discharge"], p["F_in_max"]])
        keys = ("R", "H", "discharge", "F_in_max")
        if robust_vary:
            import itertools

            signs = np.array(list(itertools.product((-1.0, 1.0), repeat=len(robust_vary))))
            corners = np.tile(nominal, (len(signs), 1))
            for j, name in enumerate(robust_vary):
                corners[:, keys.index(name)] = nominal[keys.index(name)] * (
                    1.0 + signs[:, j] * robust_vary[name]
                )
        else:
            corners = nominal[None, :]
        leak_open = np.ascontiguousarray((stages >= p["leak_start"]).astype(float))
        if ctl["name"] != "pi_smc":
            raise ValueError("the tank kernel models the pi_smc law")
        kernel = _kernel(("tank", ctl["name"]), lambda: _tank_kernel(_pi_smc_rows))
        model = nominal[:3].copy()

        def corner_costs(vectors):
            g = gains_matrix(vectors)
            n_var = corners.shape[0]
            rep = np.ascontiguousarray(np.repeat(g, n_var, axis=0))
            true_p = np.ascontiguousarray(np.tile(corners, (g.shape[0], 1)))
            leak = float(p["leak"])
            out = kernel(
                rep, true_p, model, float(x0[0]), sig, leak_open, leak, dt, phi, w_tv, BLOWUP
            )
            return out.reshape(g.shape[0], n_var)

        def cost(vectors):
            return corner_costs(vectors).max(axis=1)

        cost.corner_costs = corner_costs
        return cost

    raise ValueError(f"no kernel for plant {plant!r}")


def _law_gain_order(controller: str) -> tuple:
    return {
        "pid_smc": ("Kp", "Ki", "Kd", "k", "ksc"),
        "pi_smc": ("Kp", "Ki", "k", "ksc"),
        "pi_2smc_pd": ("Kp", "Ki", "k1", "k2", "eps1", "eps2", "c"),
        "smc": ("lam", "k", "eps"),
        "super_twisting": ("lam", "k1", "k2"),
        "terminal": ("beta", "gamma", "k", "eps"),
        "adaptive_smc": ("lam", "kbar", "eps", "mu"),
        "adaptive_super_twisting": ("lam", "omega", "eps", "mu", "alpha_m"),
        "fixed_time": ("lam", "k1", "k2", "p", "q"),
        "predefined_time": ("lam", "Tc", "p"),
        "fast_terminal": ("beta", "gamma", "c", "rho", "k", "eps"),
        "integral_smc": ("Kp", "Kd", "k"),
        "discrete_smc": ("lam", "q", "eps"),
        "twisting": ("r1", "r2"),
        "quasi_continuous": ("k",),
        "hosm": ("k", "lam"),
        "hierarchical_smc": ("c1", "c2", "a", "k", "eta"),
    }[controller]
