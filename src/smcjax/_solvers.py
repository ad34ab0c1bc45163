"""Fixed-step solvers for the closed-loop rollout.

``rk4`` is the classic fourth-order Runge-Kutta method written out in the scan body so that
its first stage, f(t_n, z_n), is also the evaluation that records u, e and s at t_n: one
vector-field evaluation fewer per step than driving a diffrax solver's ``step`` and evaluating
the outputs separately (benchmarks/bench_stepper.py measures the three designs). The other
fixed-step names drive diffrax's own solvers through ``solver.step``; ``rk4_diffrax`` is the
same classic tableau as a diffrax ERK, for cross-checking.
"""

import diffrax
import numpy as np

from ._errors import ConfigError

_RK4_TABLEAU = diffrax.ButcherTableau(
    c=np.array([0.5, 0.5, 1.0]),
    b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    b_error=np.zeros(4),
    a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
)


class ClassicRK4(diffrax.AbstractERK):
    """The classic RK4 tableau as a diffrax solver (used by ``rk4_diffrax``)."""

    tableau = _RK4_TABLEAU
    interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 4


DIFFRAX_SOLVERS = {
    "euler": diffrax.Euler,
    "heun": diffrax.Heun,
    "midpoint": diffrax.Midpoint,
    "ralston": diffrax.Ralston,
    "tsit5": diffrax.Tsit5,
    "rk4_diffrax": ClassicRK4,
}

SOLVER_ORDER = {
    "euler": 1,
    "heun": 2,
    "midpoint": 2,
    "ralston": 2,
    "tsit5": 5,
    "rk4": 4,
    "rk4_diffrax": 4,
}

FIXED_STEP_SOLVERS = ("rk4", *DIFFRAX_SOLVERS)
SOLVERS = (*FIXED_STEP_SOLVERS, "adaptive")


def check_solver(name: str) -> str:
    if name not in SOLVERS:
        raise ConfigError(f"unknown solver {name!r}; valid: {', '.join(SOLVERS)}")
    return name


def rk4_step(vector_field, t, z, dt, k1):
    """One classic RK4 step given the first stage k1 = f(t, z)."""
    half = 0.5 * dt
    k2 = vector_field(t + half, z + half * k1)
    k3 = vector_field(t + half, z + half * k2)
    k4 = vector_field(t + dt, z + dt * k3)
    return z + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
