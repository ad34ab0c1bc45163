"""Super-twisting with an adaptive gain (Shtessel, Taleb and Plestan 2012; beyond the thesis:
docs/derivations.md, "Adaptive super-twisting")."""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ..sliding import linear_surface, super_twisting
from .base import AbstractController, error_signals


class AdaptiveSuperTwisting(AbstractController, entry="adaptive_super_twisting"):
    """s = e' + lam e (2.7), s' = -alpha |s|^(1/2) sw(s) + v, v' = -beta sw(s), beta = 2 eps alpha,

        alpha' = omega sign(|s| - mu)  while alpha > alpha_m,   alpha' = omega  otherwise,

    alpha(0) = alpha_m, v(0) = 0. The law demands y''* = y_d'' + lam e' + alpha |s|^(1/2) sw(s)
    - v. Outside |s| <= mu the gain rises at omega (Shtessel's omega_1 (gamma_1/2)^(1/2)); on
    the sliding mode, inside mu, it falls at omega until the mode is about to be lost, so
    alpha and beta follow the disturbance's derivative up and down. The state is (v, alpha):
    the trace's ``v`` and ``adaptive_gain``. ``alpha`` (the setting) is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    state_names: ClassVar[tuple[str, ...]] = ("v", "adaptive_gain")

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sign")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return linear_surface(sig.e, sig.de, gains["lam"])

    def init_state(self):
        return (jnp.zeros(()), jnp.zeros(()))

    def start_state(self, sig, gains):
        """v at 0, the gain at its floor alpha_m."""
        return (jnp.zeros(()), jnp.zeros(()) + gains["alpha_m"])

    def state_rate(self, sig, s, state, gains):
        _, gain = state
        sw = self.sw(s)
        rise = gains["omega"] * jnp.sign(jnp.abs(s) - gains["mu"])
        return (
            -2.0 * gains["eps"] * gain * sw,
            jnp.where(gain > gains["alpha_m"], rise, gains["omega"]),
        )

    def control(self, t, x, state, gains, plant, params, reference):
        v, gain = state
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        law = super_twisting(s, self.sw(s), v, gain)
        target = sig.ref[2] + gains["lam"] * sig.de - law
        return plant.invert(x, target, params), s

    def windup_direction(self, x, plant, params):
        """du/dv = -1/G (as super-twisting's); the gain is left to its own rule (0)."""
        _, G = plant.affine_terms(x, params)
        return (jnp.where(G >= 0, -1.0, 1.0), jnp.zeros(()))
