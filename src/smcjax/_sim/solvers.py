"""Fixed-step solvers for the closed-loop rollout.

``rk4`` is the classic fourth-order Runge-Kutta method written out in the scan body so that
its first stage, f(t_n, z_n), is also the evaluation that records u, e and s at t_n: one
vector-field evaluation fewer per step than driving a diffrax solver's ``step`` and evaluating
the outputs separately (benchmarks/bench_stepper.py measures the three designs).

``heun``, ``midpoint``, ``ralston`` and ``tsit5`` are stepped the same way from diffrax's own
Butcher tableaus (:func:`erk_step`): the stage combinations are written out as sums of
constant times stage, where diffrax's ``AbstractERK.step`` forms them with a dot product over
the stacked stages. That dot is an op XLA:CPU cannot put inside a loop compiled as one
function (``smcjax._xla_flags``), so a scan around ``solver.step`` runs one kernel per
operation, about ten times slower (benchmarks/README.md, "Design of the hot path"). Stages
that no later stage and no output uses are never evaluated (Tsit5's seventh,
first-same-as-last stage exists for its error estimate only). ``euler`` (no stage
combination) and ``rk4_diffrax`` (the classic tableau driven through diffrax's
``solver.step``, for cross-checking) drive diffrax.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .fusion import computed_once

# The solver names are the schema's (``smcjax._spec.schema.SOLVERS``); this module implements
# each. diffrax is imported on first use: the fused solvers and the tuner's loop never need it,
# and importing it (with optimistix and lineax) is about a tenth of a `smcjax tune` process.


@functools.cache
def classic_rk4():
    """The classic RK4 tableau as a diffrax solver class (used by ``rk4_diffrax``)."""
    import diffrax

    class ClassicRK4(diffrax.AbstractERK):
        tableau = diffrax.ButcherTableau(
            c=np.array([0.5, 0.5, 1.0]),
            b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
            b_error=np.zeros(4),
            a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
        )
        interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

        def order(self, terms):
            return 4

    return ClassicRK4


def diffrax_solver(name: str):
    """The diffrax solver class of a fixed-step solver name (every name of the schema's
    ``SOLVERS`` but ``rk4`` and ``adaptive``)."""
    if name == "rk4_diffrax":
        return classic_rk4()
    import diffrax

    return {
        "euler": diffrax.Euler,
        "heun": diffrax.Heun,
        "midpoint": diffrax.Midpoint,
        "ralston": diffrax.Ralston,
        "tsit5": diffrax.Tsit5,
    }[name]


# Solvers stepped by erk_step from the tableau of the diffrax solver of the same name.
TABLEAU_SOLVERS = ("heun", "midpoint", "ralston", "tsit5")
# Solvers whose step the scan body writes out (the others drive diffrax's solver.step).
FUSED_SOLVERS = ("rk4", *TABLEAU_SOLVERS)

SOLVER_ORDER = {
    "euler": 1,
    "heun": 2,
    "midpoint": 2,
    "ralston": 2,
    "tsit5": 5,
    "rk4": 4,
    "rk4_diffrax": 4,
}


def rk4_step(vector_field, t, z, dt, k1, keep=False):
    """One classic RK4 step given the first stage k1 = f(t, z) (arrays or pytrees of them);
    with ``keep``, the stages the step reuses are kept (``smcjax._sim.fusion.computed_once``)."""
    half = 0.5 * dt
    kept = _keeper(keep, t)
    k1 = kept(k1)
    k2 = kept(vector_field(t + half, _axpy(z, half, k1)))
    k3 = kept(vector_field(t + half, _axpy(z, half, k2)))
    k4 = vector_field(t + dt, _axpy(z, dt, k3))
    return jax.tree.map(
        lambda zi, a, b, c, d: zi + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + d), z, k1, k2, k3, k4
    )


def _keeper(keep: bool, t):
    return (lambda k: computed_once(k, t)) if keep else (lambda k: k)


def _axpy(z, a, k):
    return jax.tree.map(lambda zi, ki: zi + a * ki, z, k)


def componentwise(vector_field):
    """``vector_field(t, z)`` on an (n,) state as a field on the tuple of its n components.

    Stepping the tuple forms every stage's state component by component. Under ``jax.vmap``
    each component is then one contiguous (P,) array, where the (P, n) state would make
    every stage's combination a strided (P, n) operation and every component read by the
    plant a slice of it; the plant's ``x[i]`` of the stacked tuple is the component itself
    (XLA folds the slice of a concatenate), so the arithmetic is unchanged.
    """

    def field(t, components):
        rate = vector_field(t, jnp.stack(components))
        return tuple(rate[i] for i in range(len(components)))

    return field


def split(z):
    """The components of an (n,) state, for :func:`componentwise` fields."""
    return tuple(z[i] for i in range(z.shape[0]))


def _used_stages(tableau) -> list[bool]:
    """Which stages the solution needs, directly (b_sol) or through a later needed stage."""
    n = len(tableau.b_sol)
    used = [bool(b != 0.0) for b in tableau.b_sol]
    for i in range(n - 1, 0, -1):
        if used[i]:
            for j, a in enumerate(tableau.a_lower[i - 1]):
                used[j] = used[j] or bool(a != 0.0)
    used[0] = True
    return used


def _combination(coefficients, stages):
    """sum_j a_j k_j over the non-zero a_j, as plain multiply-adds (no dot product)."""
    total = None
    for a, k in zip(coefficients, stages, strict=False):
        if a != 0.0:
            term = jax.tree.map(lambda ki, a=float(a): a * ki, k)
            total = term if total is None else jax.tree.map(jnp.add, total, term)
    return total


def erk_step(vector_field, t, z, dt, tableau, k1, keep=False):
    """One explicit Runge-Kutta step of a diffrax ``ButcherTableau`` given k1 = f(t, z).

    Stage i is k_i = f(t + c_i dt, z + dt sum_j a_ij k_j) and the step
    z + dt sum_i b_i k_i (the tableau's ``b_sol``), the same method as diffrax's solver of
    that tableau, with its sums in another order (agreement to rounding). ``keep`` as for
    :func:`rk4_step`.
    """
    used = _used_stages(tableau)
    kept = _keeper(keep, t)
    stages = [kept(k1)]
    for i, (c, row) in enumerate(zip(tableau.c, tableau.a_lower, strict=True), start=1):
        if not used[i]:
            stages.append(None)
            continue
        stage = vector_field(t + float(c) * dt, _axpy(z, dt, _combination(row, stages)))
        stages.append(kept(stage))
    return _axpy(z, dt, _combination(tableau.b_sol, stages))


def fused_step(solver: str, vector_field, t, z, dt, k1, keep=False):
    """One step of a solver of :data:`FUSED_SOLVERS` on an (n,) state given its first stage
    k1 = f(t, z), stepped component by component (:func:`componentwise`): the tuple of the
    new state's components; ``keep``: the plant's ``keep_stages``."""
    field = componentwise(vector_field)
    if solver == "rk4":
        new = rk4_step(field, t, split(z), dt, split(k1), keep)
    else:
        tableau = diffrax_solver(solver).tableau
        new = erk_step(field, t, split(z), dt, tableau, split(k1), keep)
    return new
