"""``smcjax._sim.cube_root.cbrt``, the vectorisable float64 cube root of the tank's level: within
one ulp of NumPy's ``cbrt`` over the whole float64 range, the special values of
``jnp.cbrt``, its derivative, and one compiled root per use (no copies into consumers)."""

import re

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from smcjax import _jax_setup  # noqa: F401  (float64)
from smcjax._sim.cube_root import cbrt

_cbrt = jax.jit(cbrt)


def _ulps(a, b):
    return np.abs(a - b) / np.spacing(np.abs(b))


def test_within_one_ulp_of_numpy_across_the_float64_range():
    rng = np.random.default_rng(0)
    # Log-uniform over every normal binade, both signs.
    x = np.exp2(rng.uniform(-1022.0, 1023.9, 200_000)) * rng.choice([-1.0, 1.0], 200_000)
    x = np.concatenate([x, np.nextafter(1.0, [0.0, 2.0]), [2.0**-1022, 8.0, 27.0]])
    root = np.asarray(_cbrt(x))
    assert _ulps(root, np.cbrt(x)).max() <= 1.0
    # Perfect cubes are exact.
    cubes = np.arange(1.0, 2000.0)
    np.testing.assert_array_equal(np.asarray(_cbrt(cubes**3)), cubes)


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=False))
def test_within_one_ulp_of_numpy_for_any_finite_float(x):
    root = float(_cbrt(jnp.asarray(x)))
    assert _ulps(root, np.cbrt(x)) <= 1.0 if x != 0.0 else root == 0.0


def test_special_values_are_those_of_jnp_cbrt_on_the_cpu():
    # Subnormals: XLA:CPU flushes them to zero, and jnp.cbrt gives +-0 for them as well.
    x = jnp.asarray([0.0, -0.0, jnp.inf, -jnp.inf, jnp.nan, 1e-310, -5e-324])
    root = np.asarray(_cbrt(x))
    np.testing.assert_array_equal(root, np.asarray(jax.jit(jnp.cbrt)(x)))
    np.testing.assert_array_equal(np.signbit(root), [False, True, False, True, False, False, True])


def test_derivative_is_one_third_of_x_to_the_minus_two_thirds():
    x = jnp.asarray([1e-9, 0.3, 2.0, 1e5, -7.0])
    grad = jax.vmap(jax.grad(cbrt))(x)
    np.testing.assert_allclose(grad, np.abs(x) ** (-2.0 / 3.0) / 3.0, rtol=1e-14)
    second = jax.vmap(jax.grad(jax.grad(cbrt)))(x)
    np.testing.assert_allclose(second, -2.0 / 9.0 * np.cbrt(x) ** -5, rtol=1e-13)


def test_other_dtypes_go_to_jnp_cbrt():
    x = jnp.asarray([8.0, 3.0], dtype=jnp.float32)
    assert cbrt(x).dtype == jnp.float32
    np.testing.assert_array_equal(cbrt(x), jnp.cbrt(x))


def test_each_root_is_computed_once_whatever_reads_it():
    """Four consumers of one root: the three divides of one root, not one set per consumer
    (XLA:CPU copies cheap chains into every consumer's fusion; _kept stops it)."""

    def body(_, v):
        h = cbrt(v)
        return v + 1e-3 * (jnp.sqrt(h) * v + h * h + jnp.sum(h) + h * v)

    program = jax.jit(lambda v: jax.lax.fori_loop(0, 10, body, v))
    text = program.lower(jnp.linspace(1.0, 2.0, 50)).compile().as_text()
    # 3 divides of the root, and the two x / 1 that keep its intermediate results.
    assert len(re.findall(r" divide\(", text)) <= 5
    assert len(re.findall(r" shift-left\(", text)) == 1
