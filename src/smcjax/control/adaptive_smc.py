"""First-order SMC whose gain adapts up and down (Plestan et al. 2010; beyond the thesis:
docs/derivations.md, "Adaptive SMC")."""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ..sliding import linear_surface
from .base import error_signals
from .discretisation import AbstractSignLaw


class AdaptiveSMC(AbstractSignLaw, entry="adaptive_smc"):
    """s = e' + lam e (2.7), s' = -K sw(s), with the gain K the law's state:

        K' = kbar |s| sign(|s| - eps)  while K > mu,   K' = mu  while K <= mu,   K(0) = mu.

    The law demands y''* = y_d'' + lam e' + K sw(s). Outside |s| <= eps the gain rises (as
    fast as |s| is large); inside it falls, so it settles near what the disturbance needs
    instead of only ever growing. With |d| <= D, V = s^2/2 + (K - D)^2/(2 kbar) does not
    increase while |s| > eps, so once |s| has been inside eps it stays below
    delta = (eps^2 + D^2/kbar)^(1/2) (Plestan's bound, docs/derivations.md). Inside, K falls at
    kbar |s|: as fast as the sliding is real (|s| > 0, on a sampled or fixed-step loop), not
    at all on an ideal sliding mode. ``adaptive_gain`` (the trace's column) is K. ``alpha``
    is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    state_names: ClassVar[tuple[str, ...]] = ("adaptive_gain",)

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sign")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return linear_surface(sig.e, sig.de, gains["lam"])

    def init_state(self):
        return jnp.zeros(())

    def start_state(self, sig, gains):
        """The gain starts at its floor mu."""
        return jnp.zeros(()) + gains["mu"]

    def state_rate(self, sig, s, state, gains):
        size = jnp.abs(s)
        adapt = gains["kbar"] * size * jnp.sign(size - gains["eps"])
        return jnp.where(state > gains["mu"], adapt, gains["mu"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        sw = self.switch(s, lambda: (state, 0.0))
        target = sig.ref[2] + gains["lam"] * sig.de + state * sw
        return plant.invert(x, target, params), s
