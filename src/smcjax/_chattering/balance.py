"""The harmonic balance: the limit cycle a switching loop predicts (NumPy;
docs/derivations.md, "Chattering prediction").

A cycle s = A sin(omega t) closes the loop of :mod:`smcjax._chattering.loops` when

    F(A, omega) = 1 + N(A, omega) W(j omega) = 0,
    W(j omega) = exp(-j omega delay) / ((j omega)^rho (j omega lag + 1))

(python-control's ``describing_function_response`` solves the same equation for an N of A
alone, as the intersections of the Nyquist curve of W with -1/N(A)). Two real equations in A
and omega: F is evaluated on a grid in (log A, log omega), a cell around which the argument
of F winds holds a root, halving that cell (keeping the quarter whose boundary still winds)
brings it close, and Newton's method on (Re F, Im F) polishes it. Loeb's criterion tells a
stable cycle from an unstable one: with F = X + j Y, a cycle is stable when
X_A Y_omega - X_omega Y_A > 0 (an amplitude that grows moves the balance to where the loop
damps). Of the stable roots the one of largest amplitude is the cycle the loop shows (a
relay behind a delay also balances at every odd harmonic of its first cycle's frequency,
with smaller amplitudes).
"""

from typing import NamedTuple

import numpy as np

# The grid: this many points per decade of omega, over decades about the loop's own time
# scales (1/lag, 1/delay), and of A over [A_MIN, A_MAX]; a root's cell is halved HALVINGS
# times at most in each direction, then polished by Newton's method to |F| below
# NEWTON_TOLERANCE.
OMEGA_PER_DECADE = 20
DECADES_BELOW = 6
DECADES_ABOVE = 4
A_MIN, A_MAX, A_PER_DECADE = 1e-20, 1e20, 10
HALVINGS = 12
NEWTON_STEPS = 30
NEWTON_TOLERANCE = 1e-11
# The step of the central differences of Loeb's criterion, in log A and log omega.
STEP = 1e-6


class Balance(NamedTuple):
    """A harmonic-balance solution: the frequency [rad/s], the amplitude of s and the
    describing function there (None for each where the loop has no finite-frequency cycle)."""

    frequency: float | None
    amplitude: float | None
    gain: complex | None


def frequency_response(omega, order: int, lag: float | None, delay: float):
    """W(j omega) of the lagged, delayed loop (lag None: no lag)."""
    jw = 1j * np.asarray(omega, dtype=float)
    W = np.exp(-jw * delay) / jw**order
    if lag is not None:
        W = W / (lag * jw + 1.0)
    return W


def balance_residual(loop, lag, delay, log_a, log_w):
    """F = 1 + N(A, omega) W(j omega) at A = exp(log_a), omega = exp(log_w) (broadcast)."""
    A, w = np.exp(log_a), np.exp(log_w)
    with np.errstate(all="ignore"):
        return 1.0 + loop.describing(A, w) * frequency_response(w, loop.order, lag, delay)


def _winding(F):
    """The winding number of arg F around each cell of a grid of F (axis 0: A, axis 1:
    omega), from the wrapped argument steps along its four edges."""

    def step(a, b):
        return np.angle(b / a)

    total = (
        step(F[:-1, :-1], F[1:, :-1])
        + step(F[1:, :-1], F[1:, 1:])
        + step(F[1:, 1:], F[:-1, 1:])
        + step(F[:-1, 1:], F[:-1, :-1])
    )
    return np.rint(np.nan_to_num(total) / (2.0 * np.pi)).astype(int)


def frequency_grid(lag: float | None, delay: float, omega_max=None):
    """log omega over decades about the loop's time scales (omega below ``omega_max``).

    With a delay the grid ends at 2 pi / delay: the first cycle's delay takes at most
    180 degrees (W's integrators take 90 or more and the describing functions here lead by
    at most 90), and above it exp(-j omega delay) turns too fast for the grid's steps.
    """
    scales = [1.0 / t for t in (lag, delay) if t]
    lo = np.log(min(scales)) - DECADES_BELOW * np.log(10.0)
    hi = np.log(max(scales)) + DECADES_ABOVE * np.log(10.0)
    if delay:
        hi = min(hi, np.log(2.0 * np.pi / delay))
    if omega_max is not None:
        hi = min(hi, np.log(omega_max))
    return np.linspace(lo, hi, int((hi - lo) / np.log(10.0) * OMEGA_PER_DECADE) + 1)


def _refine(loop, lag, delay, a0, a1, w0, w1):
    """The root in the cell [a0, a1] x [w0, w1] (log A, log omega): halvings while a half's
    boundary still winds, then Newton's method on (Re F, Im F); None unless |F| ends below
    NEWTON_TOLERANCE within a cell's width of the start (a grid artefact)."""
    width = (a1 - a0, w1 - w0)
    start = (0.5 * (a0 + a1), 0.5 * (w0 + w1))
    for _ in range(HALVINGS):
        a = np.array([a0, 0.5 * (a0 + a1), a1])
        w = np.array([w0, 0.5 * (w0 + w1), w1])
        hits = np.argwhere(_winding(balance_residual(loop, lag, delay, a[:, None], w[None, :])))
        if not hits.size:  # the root is on an inner edge: Newton takes it from here
            break
        i, j = hits[0]
        a0, a1, w0, w1 = a[i], a[i + 1], w[j], w[j + 1]
    x = np.array([0.5 * (a0 + a1), 0.5 * (w0 + w1)])
    for _ in range(NEWTON_STEPS):
        F = balance_residual(loop, lag, delay, x[0], x[1])
        if not np.isfinite(F):
            return None
        if abs(F) < NEWTON_TOLERANCE:
            break
        F_a, F_w = _derivatives(loop, lag, delay, x[0], x[1])
        jacobian = np.array([[F_a.real, F_w.real], [F_a.imag, F_w.imag]])
        try:
            step = np.linalg.solve(jacobian, -np.array([F.real, F.imag]))
        except np.linalg.LinAlgError:
            return None
        x = x + step
    F = balance_residual(loop, lag, delay, x[0], x[1])
    near = abs(x[0] - start[0]) <= width[0] and abs(x[1] - start[1]) <= width[1]
    return (float(x[0]), float(x[1])) if abs(F) < NEWTON_TOLERANCE and near else None


def _derivatives(loop, lag, delay, log_a, log_w):
    """dF/d log A and dF/d log omega by central differences."""
    F_a = (
        balance_residual(loop, lag, delay, log_a + STEP, log_w)
        - balance_residual(loop, lag, delay, log_a - STEP, log_w)
    ) / (2 * STEP)
    F_w = (
        balance_residual(loop, lag, delay, log_a, log_w + STEP)
        - balance_residual(loop, lag, delay, log_a, log_w - STEP)
    ) / (2 * STEP)
    return F_a, F_w


def loeb(loop, lag, delay, log_a, log_w) -> float:
    """X_A Y_omega - X_omega Y_A at a root (in log A, log omega): positive for a stable
    cycle."""
    F_a, F_w = _derivatives(loop, lag, delay, log_a, log_w)
    return float(F_a.real * F_w.imag - F_w.real * F_a.imag)


def balance_roots(loop, lag: float | None, delay: float, omega_max=None) -> list:
    """Every root of the balance on the grid: ``(A, omega, stable)``, by omega."""
    log_w = frequency_grid(lag, delay, omega_max)
    log_a = np.linspace(
        np.log(A_MIN), np.log(A_MAX), int(np.log10(A_MAX / A_MIN) * A_PER_DECADE) + 1
    )
    winding = _winding(balance_residual(loop, lag, delay, log_a[:, None], log_w[None, :]))
    roots = []
    for i, j in np.argwhere(winding != 0):
        root = _refine(loop, lag, delay, log_a[i], log_a[i + 1], log_w[j], log_w[j + 1])
        if root is None:
            continue
        a, w = root
        if any(abs(a - b) < 1e-6 and abs(w - v) < 1e-6 for b, v, _ in roots):
            continue  # one root seen from two neighbouring cells
        roots.append((a, w, loeb(loop, lag, delay, a, w) > 0))
    return sorted(
        ((float(np.exp(a)), float(np.exp(w)), s) for a, w, s in roots), key=lambda r: r[1]
    )


def harmonic_balance(loop, lag: float | None, delay: float, omega_max=None) -> Balance:
    """The limit cycle of ``loop`` (a :class:`~smcjax._chattering.loops.SwitchingLoop`)
    behind a first-order lag ``lag`` [s] (None: none) and a pure delay ``delay`` [s] (omega
    below ``omega_max``, None: the grid's end): the stable root of largest amplitude.
    ``Balance(None, None, None)`` where the balance has no stable root at a finite
    frequency."""
    if not lag and not delay:
        raise ValueError("the harmonic balance needs a lag or a delay")
    stable = [(A, w) for A, w, ok in balance_roots(loop, lag, delay, omega_max) if ok]
    if not stable:
        return Balance(None, None, None)
    A, w = max(stable)
    N = complex(np.asarray(loop.describing(np.array([A]), np.array([w])))[0])
    return Balance(w, A, N)
