"""The open loop: u = 0."""

import equinox as eqx
import jax.numpy as jnp

from .base import AbstractController, error_signals


class NoControl(AbstractController, entry="none"):
    """u = 0. The reported s is the error e."""

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return sig.e

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        return jnp.zeros_like(sig.e), self.surface(sig, state, gains)
