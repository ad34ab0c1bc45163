"""Integral sliding mode (Utkin and Shi 1996): a nominal PD loop made invariant to matched
disturbances from t = 0, without a reaching phase (beyond the thesis: docs/derivations.md,
"Integral SMC")."""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .base import error_signals
from .discretisation import AbstractSignLaw


class IntegralSMC(AbstractSignLaw, entry="integral_smc"):
    """s = e' - w, w' = -Kp e - Kd e', w(0) = e'(0): s(0) = 0 whatever the initial error.

    The nominal loop is e'' = -Kp e - Kd e' (Hurwitz for Kp, Kd > 0); w integrates its e''
    from the initial e', so s = e'(t) - e'(0) - int_0^t e''_nom is the gap between the loop and
    its nominal self. The law demands y''* = y_d'' + Kp e + Kd e' + k sw(s), i.e.
    e''* = e''_nom - k sw(s): s' = -k sw(s) - d, so with k > |d| s stays at 0 from t = 0 and
    e follows the nominal loop exactly, the disturbance rejected from the start. ``w`` is the
    law's state (the trace's column). ``alpha`` is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    state_names: ClassVar[tuple[str, ...]] = ("w",)

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return sig.de - state

    def init_state(self):
        return jnp.zeros(())

    def start_state(self, sig, gains):
        """w(0) = e'(0), so that s(0) = 0."""
        return jnp.zeros(()) + sig.de

    def state_rate(self, sig, s, state, gains):
        return -gains["Kp"] * sig.e - gains["Kd"] * sig.de

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        sw = self.switch(s, lambda: (gains["k"], 0.0))
        target = sig.ref[2] + gains["Kp"] * sig.e + gains["Kd"] * sig.de + gains["k"] * sw
        return plant.invert(x, target, params), s
