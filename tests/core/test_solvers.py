"""Observed orders of convergence of the fixed-step solvers on a smooth closed loop, and the
agreement of the fused rk4, diffrax's rk4 tableau and the adaptive reference run, and of the
tableau-stepped solvers with diffrax's own."""

from concurrent.futures import ThreadPoolExecutor

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._sim.fusion import computed_once
from smcjax._sim.solvers import TABLEAU_SOLVERS, diffrax_solver, erk_step

T1 = 1.0
# Step sizes are powers of two so that every grid is exact in binary and nests in the
# reference grid; each solver gets the range where its error is far above round-off but in
# its asymptotic regime.
COARSEST = {
    "euler": 2.0**-6,
    "heun": 2.0**-6,
    "midpoint": 2.0**-6,
    "ralston": 2.0**-6,
    "rk4": 2.0**-5,
    "rk4_diffrax": 2.0**-5,
    "tsit5": 2.0**-3,
}
ORDER = {"euler": 1, "heun": 2, "midpoint": 2, "ralston": 2, "rk4": 4, "rk4_diffrax": 4}
# The fine rk4 reference runs at 2^-10 s (~1e-3 s): 32x finer than the coarsest rk4 grid,
# so its own error (~1e-11) is far below every error measured here (>= 5e-8).
REFERENCE_DT = 2.0**-10


@pytest.fixture(scope="module")
def loop(smooth_vdp, build_scenario):
    scenario, system, params, x0, _ = build_scenario(smooth_vdp(t1=T1, dt=0.01))
    return scenario.controller.gains, system, params, x0


def _trace(loop, solver, dt):
    gains, system, params, x0 = loop
    config = sj.SimulationConfig(t1=T1, dt=dt, solver=solver)
    sol = sj.simulate(system, gains, params, x0, config)
    assert not bool(sol.diverged)
    return np.asarray(sol.states)


@pytest.fixture(scope="module")
def references(loop):
    """The fine rk4 trace and the adaptive (Tsit5, rtol 1e-10, atol 1e-12) trace saved on the
    same ~1e-3 s grid."""
    with ThreadPoolExecutor(2) as pool:
        rk4, adaptive = pool.map(lambda s: _trace(loop, s, REFERENCE_DT), ["rk4", "adaptive"])
    return {"rk4": rk4, "adaptive": adaptive}


@pytest.fixture(scope="module")
def final_states(loop):
    """Final states of each solver at dt, dt/2, dt/4 (21 programs, compiled two at a time:
    XLA releases the GIL while it compiles)."""
    jobs = [(solver, dt0 / 2**k) for solver, dt0 in COARSEST.items() for k in range(3)]
    with ThreadPoolExecutor(2) as pool:
        finals = list(pool.map(lambda job: _trace(loop, *job)[-1], jobs))
    return {solver: finals[3 * i : 3 * i + 3] for i, solver in enumerate(COARSEST)}


def _slope(dts, errors):
    return np.polyfit(np.log(dts), np.log(errors), 1)[0]


def test_references_agree(references):
    """The two independent references (fine rk4, adaptive Tsit5) agree to ~1e-10, far below
    the errors the convergence study measures."""
    np.testing.assert_allclose(
        references["adaptive"][-1], references["rk4"][-1], rtol=0, atol=1e-9
    )


@pytest.mark.parametrize("solver", list(COARSEST))
def test_observed_order(solver, final_states, references):
    """The global error at t1 scales like dt^p with the method's order p (euler 1, heun,
    midpoint and ralston 2, rk4 4; tsit5 5, at least 4.5 observed), measured against the
    fine rk4 reference and, independently, against the adaptive run."""
    dts = COARSEST[solver] / 2.0 ** np.arange(3)
    states = final_states[solver]
    for name in ("rk4", "adaptive"):
        ref = references[name][-1]
        errors = [np.linalg.norm(x - ref) for x in states]
        assert errors[-1] > 1e-8, "errors must stay far above the references' (~1e-10)"
        slope = _slope(dts, errors)
        if solver == "tsit5":
            assert slope >= 4.5, (name, slope, errors)
        else:
            assert abs(slope - ORDER[solver]) <= 0.3, (name, slope, errors)


def test_fused_rk4_equals_diffrax_rk4(final_states):
    """The fused rk4 scan body (first stage shared with the recording) is the classic
    tableau: it agrees with the same tableau driven through diffrax to 1e-12."""
    for fused, generic in zip(final_states["rk4"], final_states["rk4_diffrax"], strict=True):
        np.testing.assert_allclose(fused, generic, rtol=1e-12, atol=1e-12)


def test_rk4_matches_adaptive_at_every_grid_point(references):
    """Continuous mode with rk4 at dt ~ 1e-3 (2^-10 s) and the adaptive reference agree to
    1e-8 along the whole trace, not only at t1."""
    assert references["rk4"].shape == (2**10 + 1, 2)
    np.testing.assert_allclose(references["rk4"], references["adaptive"], rtol=0, atol=1e-8)


@pytest.mark.parametrize("solver", TABLEAU_SOLVERS)
def test_tableau_step_equals_diffrax_step(solver):
    """erk_step (stage sums written out, unused stages skipped) is diffrax's step of the same
    solver to rounding, on a nonlinear, time-dependent field."""

    def field(t, z):
        return jnp.stack([z[1], -jnp.sin(z[0]) + jnp.cos(3.0 * t) * z[1]])

    reference = diffrax_solver(solver)()
    terms = diffrax.ODETerm(lambda t, z, args: field(t, z))
    z, t, dt = jnp.array([0.7, -0.3]), 0.25, 0.05
    state = reference.init(terms, t, t + dt, z, None)
    expected, _, _, _, _ = reference.step(terms, t, t + dt, z, None, state, False)
    fused = erk_step(field, t, z, dt, diffrax_solver(solver).tableau, field(t, z))
    np.testing.assert_allclose(fused, expected, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("solver", ["heun", "tsit5"])
def test_tableau_rollout_equals_diffeqsolve(solver, loop):
    """A continuous rollout stepped from the tableau equals diffrax's diffeqsolve of the same
    closed-loop field with that solver at the same constant step, along the whole trace."""
    gains, system, params, x0 = loop
    dt = 2.0**-6
    sol = sj.simulate(system, gains, params, x0, sj.SimulationConfig(t1=T1, dt=dt, solver=solver))
    gains = {k: jnp.asarray(v, dtype=float) for k, v in gains.items()}
    z0 = system.initial_state(jnp.asarray(x0, dtype=float))
    ts = jnp.arange(int(T1 / dt) + 1) * dt
    reference = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, z, args: system.vector_field(t, z, gains, params)),
        diffrax_solver(solver)(),
        0.0,
        T1,
        dt,
        z0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.ConstantStepSize(),
    ).ys
    trace = np.concatenate([np.asarray(sol.states), np.asarray(sol.controller_state)], axis=1)
    np.testing.assert_allclose(trace, reference, rtol=1e-12, atol=1e-13)


def test_computed_once_returns_its_input_bit_for_bit():
    values = jnp.asarray([1.0, -0.0, 0.0, 3.7e300, -2.5e-300, jnp.inf, -jnp.inf, jnp.nan])
    tree = {"a": values, "b": (values[::-1], values * 2.0)}
    for t in (0.0, 0.01, 1234.5):
        kept = jax.jit(computed_once)(tree, jnp.asarray(t))
        for x, y in zip(jax.tree.leaves(kept), jax.tree.leaves(tree), strict=True):
            np.testing.assert_array_equal(
                np.asarray(x).view(np.uint64), np.asarray(y).view(np.uint64)
            )
    # The gradient passes through unchanged.
    np.testing.assert_array_equal(jax.grad(lambda v: computed_once(v, 0.5) * 3.0)(2.0), 3.0)
