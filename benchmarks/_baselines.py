"""Reference implementations of the Van der Pol PID-SMC swarm rollout.

These are the yardsticks the JAX hot path (:func:`smcjax.swarm_cost`) is measured against,
and an independent check of its numbers. Every implementation evaluates the same thing: the
closed loop of ``examples/van_der_pol_tracking.toml`` for each gain vector
``(Kp, Ki, Kd, k, ksc)`` of a ``(P, 5)`` array, and returns the ``(P,)`` ISE costs.

Problem (all in float64)
------------------------
Plant (2.47): ``x1' = x2``, ``x2' = F(x) + u + d(t)`` with ``F = -2 x1 + 3 (1 - x1^2) x2``,
``G = 1`` and the disturbance ``d(t) = 10 sin t`` (unknown to the controller). Output
``y = x1``, reference ``r(t) = 0.1 sin t``. Closed-loop state ``z = (x1, x2, I)``.

Controller: ``e = r - x1``, ``e' = r' - x2``, PID surface (3.6) ``s = Kp e + Ki I + Kd e'``,
proposed law (3.19)::

    a*    = r'' + (Ki e + Kp e' + k s + ksc |s|^alpha sat(s / phi)) / Kd
    u_raw = (a* - F) / G,   u = clip(u_raw, -200, 200),   sat(v) = clip(v, -1, 1)

with ``alpha = 0.5`` and ``phi = 0.05``. Conditional-integration anti-windup: ``I' = e``
except ``I' = 0`` when ``e (u_raw - u) > 0`` (``sign(G) = 1``; the product is non-zero only
while the actuator saturates, and positive when integrating would push further into it).

Integration: classic RK4 on ``t_n = n dt``, ``dt = 0.01``, ``N = 1000`` steps (T = 10 s),
with the control recomputed from every stage state and stage time. Cost: the trapezoidal ISE
(2.36) ``dt * sum_n (e_n^2 + e_{n+1}^2) / 2``. A rollout whose state becomes non-finite or
exceeds ``1e6`` in absolute value at a grid point stops and costs ``+inf`` (no exception).

Implementations
---------------
(a) :func:`numba_swarm_cost`: a hand-written Numba kernel, time loop outer and particle loop
    innermost over ``(P,)`` state arrays, branch-free so that LLVM vectorises the particle
    loop (this is "the compiled limit on this machine"); :func:`numba_swarm_cost_parallel`
    runs the same kernel on one block of particles per thread (``prange`` over blocks).
(b) :func:`numpy_swarm_cost`: the time loop in Python, every step vectorised over particles.
(c1) :func:`python_swarm_cost`: what a user would otherwise write: an OpenSMC-style controller
    object with ``compute(t, state)``, an RK4 step function over Python floats, one particle
    at a time; :func:`pyswarms_objective` / :func:`tune_with_pyswarms` drive it with
    ``pyswarms.single.GlobalBestPSO``.
(c2) :func:`scipy_swarm_cost`: one ``scipy.integrate.solve_ivp(method="RK45",
    max_step=dt)`` per particle with the integral state in the ODE. Adaptive, so its cost is
    close to, not equal to, the fixed-step RK4 cost.

(a), (b) and (c1) use the same floating-point expression order, so they agree bitwise
(:func:`check_agreement` checks 1e-9 relative), even on the ill-conditioned gain vectors of
the box (:func:`rounding_sensitivity`). :func:`vdp_reference_trajectory` returns the
NumPy trajectory of one gain vector for comparison with the JAX core.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numba import get_num_threads, njit, prange

GAIN_NAMES = ("Kp", "Ki", "Kd", "k", "ksc")
"""Order of the columns of a gains array."""

THESIS_GAINS = (105.0, 8.0, 0.8, 35.0, 1.5)
"""The thesis's gains for the Van der Pol example, in :data:`GAIN_NAMES` order."""

TUNING_BOUNDS = {
    "Kp": (1.0, 300.0),
    "Ki": (0.1, 100.0),
    "Kd": (0.05, 5.0),
    "k": (1.0, 100.0),
    "ksc": (0.01, 20.0),
}
"""The tuning box of the scenario (the PSO search space)."""

SCENARIO_FILE = Path(__file__).resolve().parents[1] / "examples" / "van_der_pol_tracking.toml"

# Plant (2.47): x1'' = -A x1 + MU (1 - x1^2) x1' + B u + d, with B = 1.
_PLANT_A = 2.0
_PLANT_MU = 3.0


@dataclasses.dataclass(frozen=True)
class VdpSetup:
    """Everything but the gains that defines one rollout.

    Attributes
    ----------
    x0 : tuple of float
        Initial plant state ``(x1, x2)``; the integral starts at 0.
    t0, t1, dt : float
        Time grid ``t_n = t0 + n dt``, ``n = 0 .. N`` with ``N = round((t1 - t0) / dt)``, in s.
    alpha : float
        Exponent of the power-rate term ``|s|^alpha``.
    phi : float
        Boundary-layer width of ``sat(s / phi)``.
    u_limit : float
        Actuator limit, ``u = clip(u_raw, -u_limit, u_limit)``.
    ref_amplitude, ref_omega : float
        Reference ``r(t) = ref_amplitude * sin(ref_omega * t)``.
    dist_amplitude, dist_omega : float
        Disturbance ``d(t) = dist_amplitude * sin(dist_omega * t)``.
    blowup : float
        A grid state with a component beyond this (or non-finite) ends the rollout at ``+inf``.
    """

    x0: tuple[float, float] = (math.pi / 60.0, 0.0)
    t0: float = 0.0
    t1: float = 10.0
    dt: float = 0.01
    alpha: float = 0.5
    phi: float = 0.05
    u_limit: float = 200.0
    ref_amplitude: float = 0.1
    ref_omega: float = 1.0
    dist_amplitude: float = 10.0
    dist_omega: float = 1.0
    blowup: float = 1e6

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps N."""
        return int(round((self.t1 - self.t0) / self.dt))

    def time_grid(self) -> np.ndarray:
        """The ``(N + 1,)`` grid ``t_n = t0 + n dt``."""
        return self.t0 + np.arange(self.n_steps + 1) * self.dt

    def replace(self, **changes) -> VdpSetup:
        """A copy with some fields changed (e.g. ``t1`` for the horizon sweep)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_toml(cls, path: str | Path = SCENARIO_FILE) -> VdpSetup:
        """Read the numbers of a Van der Pol PID-SMC scenario file.

        Parameters
        ----------
        path : str or Path
            A scenario TOML with the layout of ``examples/van_der_pol_tracking.toml``.

        Returns
        -------
        VdpSetup
        """
        with open(path, "rb") as f:
            doc = tomllib.load(f)
        sim, ctl = doc["simulation"], doc["controller"]
        ref, dist = doc["reference"], doc["disturbance"]
        if doc["plant"]["name"] != "van_der_pol" or ctl["name"] != "pid_smc":
            raise ValueError(f"{path}: not a Van der Pol PID-SMC scenario")
        if ctl.get("switching", "sat") != "sat" or ref["kind"] != "sine":
            raise ValueError(f"{path}: only sat switching and a sine reference are modelled")
        return cls(
            x0=(float(sim["x0"][0]), float(sim["x0"][1])),
            t0=float(sim.get("t0", 0.0)),
            t1=float(sim["t1"]),
            dt=float(sim["dt"]),
            alpha=float(ctl["alpha"]),
            phi=float(ctl["boundary"]),
            u_limit=float(ctl["u_limit"]),
            ref_amplitude=float(ref["amplitude"]),
            ref_omega=float(ref["omega"]),
            dist_amplitude=float(dist["amplitude"]),
            dist_omega=float(dist["omega"]),
        )


DEFAULT_SETUP = VdpSetup()


def _as_gains_array(gains) -> np.ndarray:
    """A C-contiguous float64 ``(P, 5)`` array (a single vector becomes ``(1, 5)``)."""
    arr = np.ascontiguousarray(np.asarray(gains, dtype=np.float64))
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != len(GAIN_NAMES):
        raise ValueError(f"gains must have shape (P, {len(GAIN_NAMES)}), got {arr.shape}")
    return arr


def random_gains(n: int, seed: int = 0, log_uniform: bool = True) -> np.ndarray:
    """``n`` gain vectors drawn inside :data:`TUNING_BOUNDS`.

    Parameters
    ----------
    n : int
        Number of vectors.
    seed : int
        Seed of ``numpy.random.default_rng``.
    log_uniform : bool
        Draw log-uniformly (the scenario tunes Kp, Ki, Kd, k in log scale), else uniformly.

    Returns
    -------
    ndarray, shape (n, 5)
    """
    rng = np.random.default_rng(seed)
    lo = np.array([TUNING_BOUNDS[name][0] for name in GAIN_NAMES])
    hi = np.array([TUNING_BOUNDS[name][1] for name in GAIN_NAMES])
    u = rng.random((n, len(GAIN_NAMES)))
    if log_uniform:
        return np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
    return lo + u * (hi - lo)


# ---------------------------------------------------------------------------------------------
# (a) Numba: time loop outer, particle loop innermost.
#
# The expression order below is mirrored exactly in (b) and (c1). Everything that depends only
# on time (reference, its derivatives, disturbance) is evaluated once per stage time, outside
# the particle loop. The particle loop has no branches (divergence is a mask, dead particles are
# frozen) so that LLVM can vectorise it; error_model="numpy" gives IEEE division (Kd = 0 gives
# inf/nan instead of a ZeroDivisionError check inside the loop).
# ---------------------------------------------------------------------------------------------


@njit(inline="always", fastmath=False, error_model="numpy")
def _pow_sqrt(a, alpha):
    """``a ** 0.5`` as a (vectorisable, correctly rounded) square root, for ``a >= 0``."""
    return math.sqrt(a)


@njit(inline="always", fastmath=False, error_model="numpy")
def _pow_general(a, alpha):
    """``a ** alpha`` through libm ``pow`` (one scalar call per element)."""
    return a**alpha


def _signal_rows(setup: VdpSetup):
    """Yield the 13 time-only values of each step (libm ``sin``/``cos``, as (b) and (c1))."""
    a, w = setup.ref_amplitude, setup.ref_omega
    b, wd = setup.dist_amplitude, setup.dist_omega
    half = 0.5 * setup.dt
    for step in range(setup.n_steps):
        t = setup.t0 + step * setup.dt
        row = []
        for tj in (t, t + half, t + setup.dt):
            sn = math.sin(w * tj)
            row += [a * sn, a * w * math.cos(w * tj), -a * (w * w) * sn, b * math.sin(wd * tj)]
        row.append(a * math.sin(w * (setup.t0 + (step + 1) * setup.dt)))
        yield row


_SIGNAL_TABLES: dict[VdpSetup, np.ndarray] = {}


def signal_table(setup: VdpSetup = DEFAULT_SETUP) -> np.ndarray:
    """The time-only signals of every RK4 stage, computed once per setup and cached.

    Parameters
    ----------
    setup : VdpSetup
        Scenario numbers.

    Returns
    -------
    ndarray, shape (N, 13)
        Row n: ``(r, r', r'', d)`` at ``t_n``, at ``t_n + dt/2`` and at ``t_n + dt``, then
        ``r(t_{n+1})`` (for the cost), with ``t_n = t0 + n dt``. The same expressions, and
        libm's ``sin``/``cos``, as the NumPy and pure-Python versions, so the values agree
        bitwise.
    """
    table = _SIGNAL_TABLES.get(setup)
    if table is None:
        table = np.array(list(_signal_rows(setup)), dtype=np.float64).reshape(-1, 13)
        table.setflags(write=False)
        _SIGNAL_TABLES[setup] = table
    return table


def _make_numba_kernel(power: Callable, parallel: bool):
    """Build the swarm kernel for one ``|s|^alpha`` implementation and loop kind.

    Parameters
    ----------
    power : numba function
        ``power(a, alpha)`` for ``a = |s| >= 0``.
    parallel : bool
        Split the swarm into one contiguous block of particles per Numba thread and run the
        blocks in a ``prange`` loop (one parallel region per call; inside a block the loops are
        those of the serial kernel, time outer and particles inner). A ``prange`` over the
        inner particle loop itself would open a parallel region at every time step.

    Returns
    -------
    numba dispatcher
        ``kernel(gains, table, x0_1, x0_2, dt, alpha, phi, u_limit, blowup) -> costs`` with
        ``table`` from :func:`signal_table`.
    """

    @njit(inline="always", fastmath=False, error_model="numpy")
    def closed_loop(x1, x2, integ, r, rd, rdd, dist, kp, ki, kd, kk, ksc, alpha, phi, u_lim):
        e = r - x1
        ed = rd - x2
        s = kp * e + ki * integ + kd * ed
        v = s / phi
        sat = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
        reach = ki * e + kp * ed + kk * s + ksc * power(abs(s), alpha) * sat
        f_drift = -_PLANT_A * x1 + _PLANT_MU * (1.0 - x1 * x1) * x2
        u_raw = rdd + reach / kd - f_drift
        u = -u_lim if u_raw < -u_lim else (u_lim if u_raw > u_lim else u_raw)
        di = 0.0 if e * (u_raw - u) > 0.0 else e
        return x2, f_drift + u + dist, di

    @njit(fastmath=False, error_model="numpy", cache=False)
    def rollout_block(gains, table, x0_1, x0_2, dt, alpha, phi, u_lim, blowup, costs):
        n = gains.shape[0]
        kp = np.ascontiguousarray(gains[:, 0])
        ki = np.ascontiguousarray(gains[:, 1])
        kd = np.ascontiguousarray(gains[:, 2])
        kk = np.ascontiguousarray(gains[:, 3])
        ksc = np.ascontiguousarray(gains[:, 4])
        x1 = np.full(n, x0_1)
        x2 = np.full(n, x0_2)
        integ = np.zeros(n)
        acc = np.zeros(n)
        alive = np.ones(n, dtype=np.bool_)
        half = 0.5 * dt
        dt6 = dt / 6.0
        for step in range(table.shape[0]):
            ra, rda, rdda, da = table[step, 0], table[step, 1], table[step, 2], table[step, 3]
            rb, rdb, rddb, db = table[step, 4], table[step, 5], table[step, 6], table[step, 7]
            rc, rdc, rddc, dc = table[step, 8], table[step, 9], table[step, 10], table[step, 11]
            r_next = table[step, 12]
            for p in range(n):
                y1, y2, yi = x1[p], x2[p], integ[p]
                g0, g1, g2, g3, g4 = kp[p], ki[p], kd[p], kk[p], ksc[p]
                k1a, k1b, k1c = closed_loop(
                    y1, y2, yi, ra, rda, rdda, da, g0, g1, g2, g3, g4, alpha, phi, u_lim
                )
                k2a, k2b, k2c = closed_loop(
                    y1 + half * k1a, y2 + half * k1b, yi + half * k1c,
                    rb, rdb, rddb, db, g0, g1, g2, g3, g4, alpha, phi, u_lim,
                )  # fmt: skip
                k3a, k3b, k3c = closed_loop(
                    y1 + half * k2a, y2 + half * k2b, yi + half * k2c,
                    rb, rdb, rddb, db, g0, g1, g2, g3, g4, alpha, phi, u_lim,
                )  # fmt: skip
                k4a, k4b, k4c = closed_loop(
                    y1 + dt * k3a, y2 + dt * k3b, yi + dt * k3c,
                    rc, rdc, rddc, dc, g0, g1, g2, g3, g4, alpha, phi, u_lim,
                )  # fmt: skip
                n1 = y1 + dt6 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
                n2 = y2 + dt6 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
                ni = yi + dt6 * (k1c + 2.0 * k2c + 2.0 * k3c + k4c)
                e_now = ra - y1
                e_next = r_next - n1
                ok = alive[p] & (abs(n1) <= blowup) & (abs(n2) <= blowup) & (abs(ni) <= blowup)
                alive[p] = ok
                x1[p] = n1 if ok else y1
                x2[p] = n2 if ok else y2
                integ[p] = ni if ok else yi
                acc[p] = acc[p] + (0.5 * (e_now * e_now + e_next * e_next) if ok else 0.0)
        for p in range(n):
            costs[p] = dt * acc[p] if alive[p] else np.inf

    if not parallel:

        @njit(fastmath=False, error_model="numpy", cache=False)
        def kernel(gains, table, x0_1, x0_2, dt, alpha, phi, u_lim, blowup):
            costs = np.empty(gains.shape[0])
            rollout_block(gains, table, x0_1, x0_2, dt, alpha, phi, u_lim, blowup, costs)
            return costs

        return kernel

    @njit(fastmath=False, error_model="numpy", cache=False, parallel=True)
    def parallel_kernel(gains, table, x0_1, x0_2, dt, alpha, phi, u_lim, blowup):
        n = gains.shape[0]
        costs = np.empty(n)
        n_blocks = max(1, min(n, get_num_threads()))
        for b in prange(n_blocks):
            lo = b * n // n_blocks
            hi = (b + 1) * n // n_blocks
            rollout_block(
                gains[lo:hi], table, x0_1, x0_2, dt, alpha, phi, u_lim, blowup, costs[lo:hi]
            )
        return costs

    return parallel_kernel


_numba_kernel_sqrt = _make_numba_kernel(_pow_sqrt, parallel=False)
_numba_kernel_pow = _make_numba_kernel(_pow_general, parallel=False)
_numba_kernel_sqrt_parallel = _make_numba_kernel(_pow_sqrt, parallel=True)
_numba_kernel_pow_parallel = _make_numba_kernel(_pow_general, parallel=True)


def _numba_call(kernel_sqrt, kernel_pow, gains, setup: VdpSetup, force_pow: bool) -> np.ndarray:
    arr = _as_gains_array(gains)
    kernel = kernel_sqrt if (setup.alpha == 0.5 and not force_pow) else kernel_pow
    return kernel(
        arr,
        signal_table(setup),
        float(setup.x0[0]),
        float(setup.x0[1]),
        float(setup.dt),
        float(setup.alpha),
        float(setup.phi),
        float(setup.u_limit),
        float(setup.blowup),
    )


def numba_swarm_cost(gains, setup: VdpSetup = DEFAULT_SETUP, force_pow: bool = False):
    """(a) Swarm ISE with the single-threaded Numba kernel (particle loop innermost).

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors in :data:`GAIN_NAMES` order.
    setup : VdpSetup
        Scenario numbers.
    force_pow : bool
        Use libm ``pow`` for ``|s|^alpha`` even when ``alpha == 0.5`` (by default a square root
        is used then, which gives the same correctly rounded value and vectorises).

    Returns
    -------
    ndarray, shape (P,)
        ISE per particle, ``+inf`` for a divergent rollout.
    """
    return _numba_call(_numba_kernel_sqrt, _numba_kernel_pow, gains, setup, force_pow)


def numba_swarm_cost_parallel(gains, setup: VdpSetup = DEFAULT_SETUP, force_pow: bool = False):
    """(a') As :func:`numba_swarm_cost`, one block of particles per Numba thread (``prange``).

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors in :data:`GAIN_NAMES` order.
    setup : VdpSetup
        Scenario numbers.
    force_pow : bool
        See :func:`numba_swarm_cost`.

    Returns
    -------
    ndarray, shape (P,)
    """
    return _numba_call(
        _numba_kernel_sqrt_parallel, _numba_kernel_pow_parallel, gains, setup, force_pow
    )


# ---------------------------------------------------------------------------------------------
# (b) NumPy: Python time loop, every operation vectorised over the particles.
# ---------------------------------------------------------------------------------------------


def _numpy_closed_loop(z, r, rd, rdd, dist, gains_t, setup: VdpSetup):
    """Closed-loop derivative for ``z`` of shape (3, P); ``gains_t`` has shape (5, P)."""
    x1, x2, integ = z
    kp, ki, kd, kk, ksc = gains_t
    e = r - x1
    ed = rd - x2
    s = kp * e + ki * integ + kd * ed
    sat = np.clip(s / setup.phi, -1.0, 1.0)
    reach = ki * e + kp * ed + kk * s + ksc * np.abs(s) ** setup.alpha * sat
    f_drift = -_PLANT_A * x1 + _PLANT_MU * (1.0 - x1 * x1) * x2
    u_raw = rdd + reach / kd - f_drift
    u = np.clip(u_raw, -setup.u_limit, setup.u_limit)
    di = np.where(e * (u_raw - u) > 0.0, 0.0, e)
    return np.stack((x2, f_drift + u + dist, di))


def _numpy_rollout(gains, setup: VdpSetup, record: bool):
    """Costs (P,) and, if ``record``, the (N + 1, P, 3) trajectory (NaN after a stop)."""
    gains_t = _as_gains_array(gains).T.copy()
    n_particles = gains_t.shape[1]
    a, w = setup.ref_amplitude, setup.ref_omega
    b, wd = setup.dist_amplitude, setup.dist_omega
    dt, half, dt6 = setup.dt, 0.5 * setup.dt, setup.dt / 6.0

    def signals(t):
        sn = math.sin(w * t)
        return a * sn, a * w * math.cos(w * t), -a * (w * w) * sn, b * math.sin(wd * t)

    z = np.empty((3, n_particles))
    z[0], z[1], z[2] = setup.x0[0], setup.x0[1], 0.0
    acc = np.zeros(n_particles)
    alive = np.ones(n_particles, dtype=bool)
    traj = None
    if record:
        traj = np.full((setup.n_steps + 1, n_particles, 3), np.nan)
        traj[0] = z.T
    with np.errstate(all="ignore"):
        for step in range(setup.n_steps):
            t = setup.t0 + step * dt
            sig_a, sig_b, sig_c = signals(t), signals(t + half), signals(t + dt)
            k1 = _numpy_closed_loop(z, *sig_a, gains_t, setup)
            k2 = _numpy_closed_loop(z + half * k1, *sig_b, gains_t, setup)
            k3 = _numpy_closed_loop(z + half * k2, *sig_b, gains_t, setup)
            k4 = _numpy_closed_loop(z + dt * k3, *sig_c, gains_t, setup)
            z_new = z + dt6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            r_next = a * math.sin(w * (setup.t0 + (step + 1) * dt))
            e_now = sig_a[0] - z[0]
            e_next = r_next - z_new[0]
            ok = alive & np.all(np.abs(z_new) <= setup.blowup, axis=0)
            acc = acc + np.where(ok, 0.5 * (e_now * e_now + e_next * e_next), 0.0)
            z = np.where(ok, z_new, z)
            alive = ok
            if record:
                traj[step + 1][ok] = z.T[ok]
            if not alive.any():
                break
    return np.where(alive, dt * acc, np.inf), traj


def numpy_swarm_cost(gains, setup: VdpSetup = DEFAULT_SETUP) -> np.ndarray:
    """(b) Swarm ISE with a Python time loop vectorised over particles.

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors in :data:`GAIN_NAMES` order.
    setup : VdpSetup
        Scenario numbers.

    Returns
    -------
    ndarray, shape (P,)
        ISE per particle, ``+inf`` for a divergent rollout.
    """
    return _numpy_rollout(gains, setup, record=False)[0]


def vdp_reference_trajectory(gains=THESIS_GAINS, setup: VdpSetup = DEFAULT_SETUP) -> np.ndarray:
    """The closed-loop trajectory of one gain vector, from the NumPy implementation (b).

    Parameters
    ----------
    gains : array_like, shape (5,)
        ``(Kp, Ki, Kd, k, ksc)``; the thesis's gains by default.
    setup : VdpSetup
        Scenario numbers.

    Returns
    -------
    ndarray, shape (N + 1, 3)
        ``(x1, x2, I)`` at ``setup.time_grid()``; rows after a divergence stop are NaN.
    """
    arr = _as_gains_array(gains)
    if arr.shape[0] != 1:
        raise ValueError("vdp_reference_trajectory takes one gain vector")
    return _numpy_rollout(arr, setup, record=True)[1][:, 0, :]


# ---------------------------------------------------------------------------------------------
# (c1) What a user would otherwise write: an OpenSMC-style controller object, an RK4 step
# function over Python floats, one particle at a time, driven by pyswarms.
# ---------------------------------------------------------------------------------------------


class SineSignal:
    """``a sin(w t)`` and its first two time derivatives.

    Parameters
    ----------
    amplitude, omega : float
        Amplitude and angular frequency (rad/s).
    """

    def __init__(self, amplitude: float, omega: float):
        self.amplitude = amplitude
        self.omega = omega

    def value(self, t: float) -> float:
        """The signal at ``t``."""
        return self.amplitude * math.sin(self.omega * t)

    def derivatives(self, t: float) -> tuple[float, float, float]:
        """``(r, r', r'')`` at ``t``."""
        sn = math.sin(self.omega * t)
        a, w = self.amplitude, self.omega
        return a * sn, a * w * math.cos(self.omega * t), -a * (w * w) * sn


class VanDerPolPlant:
    """The plant (2.47) with an additive input disturbance.

    Parameters
    ----------
    disturbance : SineSignal
        ``d(t)``, added to ``x2'``.
    """

    def __init__(self, disturbance: SineSignal):
        self.disturbance = disturbance

    @staticmethod
    def drift(x1: float, x2: float) -> float:
        """``F(x) = -2 x1 + 3 (1 - x1^2) x2`` (and ``G = 1``)."""
        return -_PLANT_A * x1 + _PLANT_MU * (1.0 - x1 * x1) * x2

    def dynamics(self, t: float, x1: float, x2: float, u: float) -> tuple[float, float]:
        """``(x1', x2')``."""
        return x2, self.drift(x1, x2) + u + self.disturbance.value(t)


def _divide(a: float, b: float) -> float:
    """``a / b`` with IEEE semantics (``x / 0`` is ``+-inf`` or NaN, not an exception).

    Keeps the pure-Python loop in step with the compiled ones for ``Kd = 0``: the law then
    saturates (bang-bang at the actuator limit) instead of failing.
    """
    try:
        return a / b
    except ZeroDivisionError:
        if a != a or a == 0.0:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


class PidSmcController:
    """PID sliding surface (3.6) with the power-rate reaching law (3.19), OpenSMC style.

    Parameters
    ----------
    gains : sequence of float
        ``(Kp, Ki, Kd, k, ksc)``.
    reference : SineSignal
        The reference ``r(t)``.
    plant : VanDerPolPlant
        The model the law inverts (``F``; ``G = 1``).
    alpha, phi, u_limit : float
        Power-rate exponent, boundary layer, actuator limit.
    """

    def __init__(self, gains, reference, plant, alpha=0.5, phi=0.05, u_limit=200.0):
        self.kp, self.ki, self.kd, self.k, self.ksc = (float(g) for g in gains)
        self.reference = reference
        self.plant = plant
        self.alpha, self.phi, self.u_limit = alpha, phi, u_limit
        # |s|^alpha. For alpha = 1/2 use the correctly rounded square root, as NumPy's ``**``
        # (and XLA's pow-by-constant simplification) do: libm pow(a, 0.5) differs from it by
        # one ulp for about 1 in 1000 arguments, which is enough to move the cost of the
        # ill-conditioned gain vectors (see ``rounding_sensitivity``) by up to a few percent.
        self._power = math.sqrt if alpha == 0.5 else (lambda a: a**alpha)

    @staticmethod
    def _clip(v: float, lo: float, hi: float) -> float:
        # Propagates NaN (unlike min/max, whose result depends on argument order).
        return lo if v < lo else (hi if v > hi else v)

    def compute(self, t: float, state: Sequence[float]) -> tuple[float, float]:
        """The control and the integral's rate for ``state = (x1, x2, I)`` at ``t``.

        Returns
        -------
        u : float
            The saturated control.
        integral_rate : float
            ``I'``: the error, or 0 while integrating would deepen the saturation.
        """
        x1, x2, integ = state
        r, rd, rdd = self.reference.derivatives(t)
        e = r - x1
        ed = rd - x2
        s = self.kp * e + self.ki * integ + self.kd * ed
        sat = self._clip(_divide(s, self.phi), -1.0, 1.0)
        reach = self.ki * e + self.kp * ed + self.k * s + self.ksc * self._power(abs(s)) * sat
        u_raw = rdd + _divide(reach, self.kd) - self.plant.drift(x1, x2)
        u = self._clip(u_raw, -self.u_limit, self.u_limit)
        integral_rate = 0.0 if e * (u_raw - u) > 0.0 else e
        return u, integral_rate


def rk4_step(f, t: float, z: Sequence[float], dt: float) -> list[float]:
    """One classic RK4 step of ``z' = f(t, z)`` over Python floats."""
    half = 0.5 * dt
    k1 = f(t, z)
    k2 = f(t + half, [zi + half * ki for zi, ki in zip(z, k1, strict=True)])
    k3 = f(t + half, [zi + half * ki for zi, ki in zip(z, k2, strict=True)])
    k4 = f(t + dt, [zi + dt * ki for zi, ki in zip(z, k3, strict=True)])
    dt6 = dt / 6.0
    return [
        zi + dt6 * (a + 2.0 * b + 2.0 * c + d)
        for zi, a, b, c, d in zip(z, k1, k2, k3, k4, strict=True)
    ]


def _build_loop(gains, setup: VdpSetup):
    reference = SineSignal(setup.ref_amplitude, setup.ref_omega)
    plant = VanDerPolPlant(SineSignal(setup.dist_amplitude, setup.dist_omega))
    controller = PidSmcController(
        gains, reference, plant, alpha=setup.alpha, phi=setup.phi, u_limit=setup.u_limit
    )

    def closed_loop(t, z):
        u, integral_rate = controller.compute(t, z)
        dx1, dx2 = plant.dynamics(t, z[0], z[1], u)
        return [dx1, dx2, integral_rate]

    return reference, closed_loop


def python_rollout_cost(gains, setup: VdpSetup = DEFAULT_SETUP) -> float:
    """(c1) ISE of one gain vector with the per-particle pure-Python RK4 loop.

    Parameters
    ----------
    gains : sequence of float, length 5
        ``(Kp, Ki, Kd, k, ksc)``.
    setup : VdpSetup
        Scenario numbers.

    Returns
    -------
    float
        The ISE, ``inf`` for a divergent rollout.
    """
    reference, closed_loop = _build_loop(gains, setup)
    z = [setup.x0[0], setup.x0[1], 0.0]
    dt, blowup = setup.dt, setup.blowup
    acc = 0.0
    try:
        for step in range(setup.n_steps):
            t = setup.t0 + step * dt
            z_new = rk4_step(closed_loop, t, z, dt)
            if not all(abs(zi) <= blowup for zi in z_new):  # also catches NaN
                return math.inf
            e_now = reference.value(t) - z[0]
            e_next = reference.value(setup.t0 + (step + 1) * dt) - z_new[0]
            acc = acc + 0.5 * (e_now * e_now + e_next * e_next)
            z = z_new
    except (OverflowError, ValueError):
        return math.inf
    return dt * acc


def python_swarm_cost(gains, setup: VdpSetup = DEFAULT_SETUP) -> np.ndarray:
    """(c1) Swarm ISE, one :func:`python_rollout_cost` per particle.

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors in :data:`GAIN_NAMES` order.
    setup : VdpSetup
        Scenario numbers.

    Returns
    -------
    ndarray, shape (P,)
    """
    arr = _as_gains_array(gains)
    return np.array([python_rollout_cost(row.tolist(), setup) for row in arr])


def pyswarms_objective(gains: np.ndarray) -> np.ndarray:
    """The objective handed to ``pyswarms.single.GlobalBestPSO``: (P, 5) -> (P,) ISE."""
    return python_swarm_cost(gains, DEFAULT_SETUP)


def tune_with_pyswarms(n_particles: int = 50, iters: int = 10, seed: int = 0):
    """Tune the five gains with pyswarms' global-best PSO over the (c1) objective.

    Parameters
    ----------
    n_particles : int
        Swarm size.
    iters : int
        PSO iterations.
    seed : int
        NumPy global seed (pyswarms draws its initial swarm from ``np.random``).

    Returns
    -------
    best_cost : float
    best_gains : ndarray, shape (5,)
    """
    import pyswarms

    np.random.seed(seed)  # noqa: NPY002 (pyswarms only uses the legacy global generator)
    lo = np.array([TUNING_BOUNDS[name][0] for name in GAIN_NAMES])
    hi = np.array([TUNING_BOUNDS[name][1] for name in GAIN_NAMES])
    optimizer = pyswarms.single.GlobalBestPSO(
        n_particles=n_particles,
        dimensions=len(GAIN_NAMES),
        options={"c1": 1.49445, "c2": 1.49445, "w": 0.729},
        bounds=(lo, hi),
    )
    best_cost, best_gains = optimizer.optimize(pyswarms_objective, iters=iters, verbose=False)
    return float(best_cost), np.asarray(best_gains)


# ---------------------------------------------------------------------------------------------
# (c2) scipy.integrate.solve_ivp (RK45, max_step = dt), integral state in the ODE.
# ---------------------------------------------------------------------------------------------


class _EvaluationBudgetExceeded(RuntimeError):
    pass


def scipy_rollout_cost(
    gains,
    setup: VdpSetup = DEFAULT_SETUP,
    rtol: float = 1e-3,
    atol: float = 1e-6,
    max_evaluations: int = 200_000,
) -> float:
    """(c2) ISE of one gain vector with ``solve_ivp(method="RK45", max_step=dt)``.

    The solution is sampled on the fixed grid (``t_eval``) and the ISE taken by the same
    trapezoidal rule; tolerances are SciPy's defaults unless given. A divergence (the terminal
    event ``max |z| = blowup``, a solver failure or a non-finite sample) costs ``inf``, and so
    does a rollout that needs more than ``max_evaluations`` right-hand sides: a regular one
    takes about 6,000, but near-bang-bang gains (Kd -> 0) drive RK45's step to ~1e-12 s and
    would otherwise run for hours.

    Parameters
    ----------
    gains : sequence of float, length 5
        ``(Kp, Ki, Kd, k, ksc)``.
    setup : VdpSetup
        Scenario numbers.
    rtol, atol : float
        ``solve_ivp`` tolerances.
    max_evaluations : int
        Give up (``inf``) after this many right-hand-side evaluations.

    Returns
    -------
    float
    """
    from scipy.integrate import solve_ivp

    reference, closed_loop = _build_loop(gains, setup)
    grid = setup.time_grid()

    def blowup_event(t, z):
        return setup.blowup - max(abs(z[0]), abs(z[1]), abs(z[2]))

    blowup_event.terminal = True
    evaluations = 0

    def rhs(t, z):
        nonlocal evaluations
        evaluations += 1
        if evaluations > max_evaluations:
            raise _EvaluationBudgetExceeded
        return closed_loop(t, z.tolist())

    try:
        with np.errstate(all="ignore"):
            sol = solve_ivp(
                rhs,
                (grid[0], grid[-1]),
                [setup.x0[0], setup.x0[1], 0.0],
                method="RK45",
                t_eval=grid,
                max_step=setup.dt,
                rtol=rtol,
                atol=atol,
                events=blowup_event,
            )
    except (_EvaluationBudgetExceeded, OverflowError, ValueError):
        return math.inf
    if sol.status != 0 or sol.y.shape[1] != grid.size or not np.all(np.isfinite(sol.y)):
        return math.inf
    err = np.array([reference.value(t) for t in grid]) - sol.y[0]
    e2 = err * err
    return float(setup.dt * np.sum(0.5 * (e2[:-1] + e2[1:])))


def scipy_swarm_cost(gains, setup: VdpSetup = DEFAULT_SETUP, **solver_options) -> np.ndarray:
    """(c2) Swarm ISE, one :func:`scipy_rollout_cost` per particle.

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors in :data:`GAIN_NAMES` order.
    setup : VdpSetup
        Scenario numbers.
    **solver_options
        ``rtol`` / ``atol`` passed on.

    Returns
    -------
    ndarray, shape (P,)
    """
    arr = _as_gains_array(gains)
    return np.array([scipy_rollout_cost(row.tolist(), setup, **solver_options) for row in arr])


# ---------------------------------------------------------------------------------------------
# Agreement checks.
# ---------------------------------------------------------------------------------------------


def relative_difference(a, b) -> np.ndarray:
    """Elementwise ``|a - b| / max(|a|, |b|)``; 0 where both are equal (including both inf).

    A NaN, or one infinite and one finite value, gives ``inf``.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    with np.errstate(all="ignore"):
        scale = np.maximum(np.abs(a), np.abs(b))
        rel = np.abs(a - b) / np.where(scale > 0, scale, 1.0)
    rel = np.where(a == b, 0.0, rel)
    return np.where(np.isnan(rel), np.inf, rel)


def rounding_sensitivity(gains, setup: VdpSetup = DEFAULT_SETUP) -> np.ndarray:
    """How much each cost moves under one-ulp perturbations of the inputs.

    Some gain vectors of the tuning box (mostly small Kd, i.e. high loop gain, where the RK4
    discretisation chatters against the actuator limit) give a chaotic discrete closed loop:
    their cost changes by up to tens of percent when ``x0`` or a gain moves by one ulp. Two
    implementations can then only agree to 1e-9 if they perform bitwise the same arithmetic
    (same operation order, no FMA contraction, same ``sqrt``/``sin``), which (a), (b) and
    (c1) do and XLA, which contracts multiply-adds into FMAs on CPU, does not.

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors.
    setup : VdpSetup
        Scenario numbers.

    Returns
    -------
    ndarray, shape (P,)
        The largest relative cost change (Numba kernel) over the perturbations
        ``x1(0) -> nextafter(x1(0), +inf)`` and ``g -> nextafter(g, +inf)`` for each gain.
    """
    arr = _as_gains_array(gains)
    base = numba_swarm_cost(arr, setup)
    x1_up = float(np.nextafter(setup.x0[0], np.inf))
    worst = relative_difference(
        numba_swarm_cost(arr, setup.replace(x0=(x1_up, setup.x0[1]))), base
    )
    for j in range(arr.shape[1]):
        bumped = arr.copy()
        bumped[:, j] = np.nextafter(bumped[:, j], np.inf)
        worst = np.maximum(worst, relative_difference(numba_swarm_cost(bumped, setup), base))
    return worst


RK4_REAL_STABILITY_LIMIT = 2.785293563405282
"""RK4's stability interval on the negative real axis: ``|lambda| dt`` below this is stable."""


def surface_pole_step(gains, setup: VdpSetup = DEFAULT_SETUP) -> np.ndarray:
    """``|lambda_fast| dt`` of the PID surface, against :data:`RK4_REAL_STABILITY_LIMIT`.

    On the surface ``s = 0`` the error obeys ``Kd e'' + Kp e' + Ki e = 0``; its fast root is
    about ``-Kp / Kd``. Where ``|lambda_fast| dt`` exceeds RK4's real stability limit the
    discrete sliding motion is unstable: the loop chatters against the actuator limit, the
    dt = 0.01 s cost is far from the converged one and is chaotic (ill-conditioned, see
    :func:`rounding_sensitivity`). About a fifth of the log-uniform tuning box is there.

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors.
    setup : VdpSetup
        Scenario numbers (``dt``).

    Returns
    -------
    ndarray, shape (P,)
    """
    arr = _as_gains_array(gains)
    kp, ki, kd = arr[:, 0], arr[:, 1], arr[:, 2]
    with np.errstate(all="ignore"):
        disc = np.sqrt((kp * kp - 4.0 * kd * ki).astype(complex))
        fast = np.maximum(np.abs((-kp + disc) / (2.0 * kd)), np.abs((-kp - disc) / (2.0 * kd)))
    return fast * setup.dt


def check_agreement(gains, setup: VdpSetup = DEFAULT_SETUP, rtol: float = 1e-9) -> dict:
    """Evaluate (a), (b) and (c1) on the same gains and check they agree.

    Parameters
    ----------
    gains : array_like, shape (P, 5) or (5,)
        Gain vectors.
    setup : VdpSetup
        Scenario numbers.
    rtol : float
        Largest allowed relative difference to (b).

    Returns
    -------
    dict
        ``costs`` (name -> (P,) array) and ``max_rel_diff`` (name -> float, against (b)).

    Raises
    ------
    AssertionError
        If any implementation departs from (b) by more than ``rtol``.
    """
    reference = numpy_swarm_cost(gains, setup)
    costs = {
        "numpy": reference,
        "numba": numba_swarm_cost(gains, setup),
        "python": python_swarm_cost(gains, setup),
    }
    worst = {name: float(np.max(relative_difference(c, reference))) for name, c in costs.items()}
    bad = {name: w for name, w in worst.items() if w > rtol}
    if bad:
        raise AssertionError(f"implementations disagree with numpy beyond {rtol:g}: {bad}")
    return {"costs": costs, "max_rel_diff": worst}


if __name__ == "__main__":
    sample = np.vstack([THESIS_GAINS, random_gains(8, seed=1)])
    result = check_agreement(sample)
    print("costs (numpy):", result["costs"]["numpy"])
    print("rounding sensitivity:", rounding_sensitivity(sample))
    print("max relative difference to numpy:", result["max_rel_diff"])
    print("scipy RK45:", scipy_swarm_cost(sample[:1]), "vs RK4", result["costs"]["numpy"][:1])
