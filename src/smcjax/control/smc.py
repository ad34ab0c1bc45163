"""The classical first-order SMC ("1-SMC"): linear surface, exponential reaching law."""

import equinox as eqx

from ..sliding import exponential, linear_surface
from .base import error_signals
from .discretisation import AbstractSignLaw


class SMC(AbstractSignLaw, entry="smc"):
    """s = e' + lam e (2.7), s' = -eps sw(s) - k s (2.23).

    From s' = e'' + lam e' = y_d'' - y'' + lam e' the law demands
    y''* = y_d'' + lam e' + k s + eps sw(s). Sampled, the switching term may be discretised
    implicitly (``discretisation``; docs/derivations.md, "Implicit discretisation").
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return linear_surface(sig.e, sig.de, gains["lam"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        sw = self.switch(s, lambda: (gains["eps"], -gains["k"] * s))
        law = exponential(s, sw, gains["eps"], gains["k"])
        target = sig.ref[2] + gains["lam"] * sig.de - law
        return plant.invert(x, target, params), s
