"""JAX settings smcjax relies on: float64 for simulation accuracy (docs/precision.md).

``SMCJAX_X64=0`` in the environment leaves JAX's default (float32), for exploratory runs where
accuracy is not the point.
"""

import os

import jax

if os.environ.get("SMCJAX_X64", "1") != "0":
    jax.config.update("jax_enable_x64", True)
