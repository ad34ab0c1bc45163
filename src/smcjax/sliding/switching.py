"""Switching functions: the ideal sign and its boundary-layer replacements (2.28)-(2.29)."""

import jax.numpy as jnp

from .._spec.errors import ConfigError


def sign(s, phi=None):
    """sign(s); ``phi`` is ignored (kept for a uniform signature)."""
    return jnp.sign(s)


def sat(s, phi):
    """sat(s/phi): s/phi inside the boundary layer |s| <= phi, sign(s) outside (2.29)."""
    return jnp.clip(s / phi, -1.0, 1.0)


def tanh_switch(s, phi):
    """tanh(s/phi): a smooth boundary layer of width ~phi."""
    return jnp.tanh(s / phi)


SWITCHING_FUNCTIONS = {"sign": sign, "sat": sat, "tanh": tanh_switch}


def switching_function(name: str):
    """Look up a switching function by its scenario name."""
    try:
        return SWITCHING_FUNCTIONS[name]
    except KeyError:
        valid = ", ".join(SWITCHING_FUNCTIONS)
        raise ConfigError(f"unknown switching function {name!r}; valid: {valid}") from None
