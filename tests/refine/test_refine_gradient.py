"""The gradient refinement follows is the derivative of the tuner's cost.

For every tunable law, the gradient of the ISE through the whole rollout (forward mode, the
refiner's default) agrees with central finite differences to a relative error below 1e-4 at
three points of gain space; reverse mode gives the same derivative.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from smooth_cases import CONTROLLER_CASES, smooth_scenario

from smcjax._tuning.cost import make_cost
from smcjax._tuning.refine import forward_mode

RELATIVE_STEP = 1e-5


def _points(scenario, count=3, seed=0):
    """The scenario's gains and ``count - 1`` points within +-30 % of them."""
    base = np.array([scenario.controller.gains[n] for n in scenario.tuning.names])
    rng = np.random.default_rng(seed)
    return np.vstack([base, base * rng.uniform(0.7, 1.3, (count - 1, base.size))])


def _central_differences(values, points, steps):
    """Central differences from the costs at points + h e_i (rows 0..D-1) and - h e_i."""
    dims = points.shape[1]
    plus, minus = values[:, :dims], values[:, dims:]
    return (plus - minus) / (2.0 * steps)


@pytest.mark.parametrize("name", list(CONTROLLER_CASES))
def test_gradient_matches_central_differences(name):
    scenario = smooth_scenario(name)
    cost = make_cost(scenario)
    points = _points(scenario)
    count, dims = points.shape
    steps = RELATIVE_STEP * points
    offsets = np.concatenate([np.eye(dims), -np.eye(dims)])  # (2D, D)
    probes = points[:, None, :] + offsets[None] * steps[:, None, :]
    # One compiled program evaluates the gradients and every probe's cost (the primal of
    # the same forward-mode evaluation).
    value_and_grad = jax.jit(jax.vmap(jax.value_and_grad(forward_mode(cost))))
    values, grads = value_and_grad(jnp.asarray(np.vstack([points, probes.reshape(-1, dims)])))
    values, grads = np.asarray(values), np.asarray(grads)[:count]
    assert np.all(np.isfinite(values)) and np.all(np.isfinite(grads))
    fd = _central_differences(values[count:].reshape(count, 2 * dims), points, steps)
    relative = np.abs(fd - grads) / np.abs(grads)
    assert relative.max() < 1e-4, f"{name}: relative errors {relative}"


def test_reverse_mode_equals_forward_mode():
    scenario = smooth_scenario("pid")
    cost = make_cost(scenario)
    point = jnp.asarray(_points(scenario)[1])
    value_f, grad_f = jax.jit(jax.value_and_grad(forward_mode(cost)))(point)
    value_r, grad_r = jax.jit(jax.value_and_grad(cost))(point)
    assert float(value_f) == pytest.approx(float(value_r), rel=1e-13)
    np.testing.assert_allclose(np.asarray(grad_f), np.asarray(grad_r), rtol=1e-10)
