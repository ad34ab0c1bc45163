"""JAX settings smcjax relies on: float64 for simulation accuracy."""

import jax

jax.config.update("jax_enable_x64", True)
