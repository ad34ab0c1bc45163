"""A float64 cube root of elementwise arithmetic, which XLA vectorises.

XLA:CPU evaluates ``cbrt`` as a scalar ``pow`` call per element (about 16 ns on the benchmark
machine), which made the cube root from the conical tank's volume to its level most of the
tank's rollout time. :func:`cbrt` is the algorithm of FreeBSD's ``s_cbrt.c`` (Bruce Evans):
a 5-bit estimate from the exponent bits, a polynomial to 23 bits, then one Newton step whose
rounding is controlled, to 53 bits with an error below 0.667 ulp. Written with bit casts and
multiplies (no integer divide), it vectorises: about 3 ns per element inside a fused loop.
It agrees with NumPy's ``cbrt`` to one ulp (tests/test_cube_root.py), where ``jnp.cbrt``
differs from it by up to 3 ulp.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .fusion import computed_once

# s_cbrt.c's B1 = (1023 - 1023/3 - 0.03306235651) 2^20: the biased exponent and leading
# mantissa bits (the high word) divided by 3, plus B1, are the high word of an estimate of
# the cube root good to 5 bits. P0..P4: the polynomial that takes it to 23 bits.
_B1 = np.uint64(715094163)
_P0 = 1.87595182427177009643
_P1 = -1.88497979543377169875
_P2 = 1.621429720105354466140
_P3 = -0.758397934778766047437
_P4 = 0.145996192886612446982
_SMALLEST_NORMAL = 2.0**-1022
_HIGH_MASK = np.uint64(0x7FFFFFFF)
# floor(n / 3) = (n * 0xAAAAAAAB) >> 33 for every n < 2^32; a 64-bit integer divide does not
# vectorise.
_THIRD = np.uint64(0xAAAAAAAB)
_ROUND_23 = np.uint64(0x80000000)
_KEEP_23 = np.uint64(0xFFFFFFFFC0000000)
_32 = np.uint64(32)
_33 = np.uint64(33)


def _cbrt_normal(a):
    """cbrt(a) for finite, normal a > 0."""
    high = (lax.bitcast_convert_type(a, jnp.uint64) >> _32) & _HIGH_MASK
    t = lax.bitcast_convert_type((((high * _THIRD) >> _33) + _B1) << _32, jnp.float64)
    r = (t * t) * (t / a)
    t = t * ((_P0 + r * (_P1 + r * _P2)) + ((r * r) * r) * (_P3 + r * _P4))
    # Round t away from zero to 23 bits, so that t * t below is exact.
    bits = lax.bitcast_convert_type(t, jnp.uint64)
    # Kept (``computed_once``): without it the estimate and the polynomial are recomputed
    # in each of t's three uses below (measured).
    t = computed_once(lax.bitcast_convert_type((bits + _ROUND_23) & _KEEP_23, jnp.float64), a)
    # One Newton step to 53 bits, in s_cbrt.c's order of operations.
    r = a / (t * t)
    r = (r - t) / ((t + t) + r)
    return computed_once(t + t * r, a)


@jax.custom_jvp
def cbrt(x):
    """Cube root of an array, as ``jnp.cbrt`` on XLA:CPU: odd, cbrt(+-0) = +-0,
    cbrt(+-inf) = +-inf, NaN stays NaN, and a subnormal x is +-0 (XLA:CPU flushes subnormal
    operands to zero, so ``jnp.cbrt`` gives 0 there too). Within one ulp of the correctly
    rounded root for float64; other dtypes go to ``jnp.cbrt``. Derivative x' / (3 cbrt(x)^2).
    """
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jnp.cbrt(x)
    a = jnp.abs(x)
    regular = (a >= _SMALLEST_NORMAL) & (a < jnp.inf)
    root = _cbrt_normal(jnp.where(regular, a, 1.0))
    tiny = jnp.where(a < _SMALLEST_NORMAL, x * 0.0, x)  # +-0 for zero and subnormals
    return jnp.where(regular, jnp.where(x < 0.0, -root, root), tiny)


@cbrt.defjvp
def _cbrt_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    y = cbrt(x)
    return y, dx / (3.0 * y * y)
