"""The PID baseline of Figures 3.2-3.4."""

import equinox as eqx
import jax.numpy as jnp

from .base import AbstractIntegralController, error_signals


class PID(AbstractIntegralController, entry="pid"):
    """u = sgn(G) (Kp e + Ki int e + Kd e').

    ``sgn(G)`` is the plant's ``input_sign`` (negative for the pendulum, whose cart force
    tips it the other way), so positive gains mean negative feedback on every plant. Anti-windup
    is conditional integration (the closed loop freezes I while the output saturates in the
    direction the error pushes). On a plant of relative degree 1 (the tank) e' is not a state
    function, so Kd must be 0 there. The reported s is the PID sum itself.

    The thesis prints no PID gains (its 105, 4, 0.8 are the PID-SMC surface's, and as a plain
    PID on the upright pendulum they give a closed-loop pair with zeta ~ 0.06). The defaults
    are smcjax's choice for the pendulum, those of ``smcjax reproduce``: the loop linearised
    at upright has omega_n = 9.7 rad/s, zeta = 0.59 (without Ki).
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        total = gains["Kp"] * sig.e + gains["Ki"] * state
        if sig.de is not None:
            total = total + gains["Kd"] * sig.de
        return total

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        return plant.input_sign * s, s

    def windup_direction(self, x, plant, params):
        """du/dI = sgn(G) Ki: the plant's input sign."""
        return jnp.asarray(plant.input_sign, dtype=float)
