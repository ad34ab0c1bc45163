"""The open loop: u = 0."""

import jax.numpy as jnp

from .base import AbstractController, error_signals


class NoControl(AbstractController):
    """u = 0. The reported s is the error e."""

    name = "none"
    gain_names = ()
    relative_degrees = (1, 2)

    def surface(self, sig, integral, gains):
        return sig.e

    def control(self, t, x, integral, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        return jnp.zeros_like(sig.e), self.surface(sig, integral, gains)
