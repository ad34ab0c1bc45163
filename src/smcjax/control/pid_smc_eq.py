"""PID-surface SMC by equivalent control plus a switching term (3.14, 3.31)."""

import equinox as eqx

from ..sliding import constant_rate, pid_surface
from .base import AbstractIntegralController, error_signals
from .discretisation import AbstractSignLaw


class PIDSMCEquivalent(AbstractIntegralController, AbstractSignLaw, entry="pid_smc_eq"):
    """u = u_eq + u_sw on s = Kp e + Kd e' + Ki int e (3.6).

    s' = Ki e + Kp e' + Kd (y_d'' - F - G u - d) (3.13). u_eq makes s' = 0 (3.14) and the
    switching part adds the constant-rate law (2.22), s' = -eps sw(s); together
    y''* = y_d'' + (Ki e + Kp e' + eps sw(s)) / Kd. The thesis's (3.14) carries a leading minus
    that contradicts its own (3.13) (docs/derivations.md, "The laws"); (3.31) uses eps = 1.
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return pid_surface(sig.e, sig.de, state, gains["Kp"], gains["Ki"], gains["Kd"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        law = constant_rate(self.switch(s, lambda: (gains["eps"], 0.0)), gains["eps"])
        target = sig.ref[2] + (gains["Ki"] * sig.e + gains["Kp"] * sig.de - law) / gains["Kd"]
        return plant.invert(x, target, params), s
