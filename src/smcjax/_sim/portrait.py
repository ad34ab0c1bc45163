"""The data of a closed loop's phase portrait (:func:`smcjax.plot.phase_portrait`): rollouts
from a grid of initial states, vmapped into one compiled call, and the sliding variable on a
grid of the same plane."""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.schema import Scenario
from .build import build_closed_loop
from .simulate import rollout
from .views import loop_functions


class Portrait(NamedTuple):
    """What :func:`portrait` computes, as NumPy arrays.

    Attributes
    ----------
    ts : (N+1,) time grid
    states : (P, N+1, n) the P rollouts' display states (NaN after a divergence)
    diverged : (P,) bool
    grid : (R, R, 2) the plane's points (the two plotted display components)
    surface : (R, R) the sliding variable s at each point, at t = 0 with the controller's
        states at rest (the integral I = 0)
    """

    ts: np.ndarray
    states: np.ndarray
    diverged: np.ndarray
    grid: np.ndarray
    surface: np.ndarray


@eqx.filter_jit
def _rollouts(system, gains, params, starts, config):
    def one(x0):
        solution = rollout(system, gains, params, x0, config)
        return solution.states, solution.diverged

    return jax.vmap(one)(starts)


@eqx.filter_jit
def _surface(loop, params, points):
    def one(display):
        z = loop.initial(loop.system.plant.to_state(display, params), params)
        return loop.outputs(0.0, z, params)[2]

    return jax.vmap(one)(points)


def portrait(scenario: Scenario, axes, starts, base, grid) -> Portrait:
    """Rollouts of ``scenario``'s closed loop from each row of ``starts`` ((P, n) display
    states), and s on the plane of display components ``axes`` = (i, j) at the points
    ``grid`` ((R, R, 2)), the other components at ``base`` (the scenario's x0)."""
    system, params, _, config = build_closed_loop(scenario)
    params = jax.tree.map(lambda v: jnp.asarray(v, dtype=float), params)
    gains = {k: jnp.asarray(v, dtype=float) for k, v in scenario.controller.gains.items()}
    states, diverged = _rollouts(system, gains, params, jnp.asarray(starts, dtype=float), config)
    flat = np.asarray(grid, dtype=float).reshape(-1, 2)
    points = np.tile(np.asarray(base, dtype=float), (flat.shape[0], 1))
    points[:, list(axes)] = flat
    surface = _surface(loop_functions(scenario), params, jnp.asarray(points))
    return Portrait(
        ts=np.arange(config.num_steps + 1) * config.dt,
        states=np.asarray(states),
        diverged=np.asarray(diverged),
        grid=np.asarray(grid, dtype=float),
        surface=np.asarray(surface).reshape(np.shape(grid)[:2]),
    )
