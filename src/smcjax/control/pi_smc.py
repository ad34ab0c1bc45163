"""The tank's law (5.8)-(5.9): a PI surface with the power-rate exponential reaching law."""

import equinox as eqx

from ..sliding import pi_surface, power_rate, power_rate_exponential
from .base import AbstractIntegralController, error_signals
from .discretisation import AbstractSignLaw


class PISMC(AbstractIntegralController, AbstractSignLaw, entry="pi_smc"):
    """s = Kp e + Ki int e on a plant of relative degree 1 (the conical tank).

    s' = Kp (y_d' - F - G u) + Ki e; imposing (3.16) gives

        u = (Kp G)^-1 [Ki e + Kp (y_d' - F) + k s + ksc |s|^alpha sw(s)]

    (5.9) in the convention e = y_d - y. The thesis's chapter 5 writes e = h - h_d and a PID
    surface, but divides by Kp g, which only fits this PI surface: a Kd e' term would put u inside
    s (docs/derivations.md, "The laws"). The thesis's Kd = 0.8 for the tank therefore has no role.
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return pi_surface(sig.e, state, gains["Kp"], gains["Ki"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        # (height, drift) = (ksc |s|^alpha, -k s), for the implicit step only.
        sw = self.switch(
            s, lambda: (-power_rate(s, 1.0, gains["ksc"], self.alpha), -gains["k"] * s)
        )
        law = power_rate_exponential(s, sw, gains["k"], gains["ksc"], self.alpha)
        target = sig.ref[1] + (gains["Ki"] * sig.e - law) / gains["Kp"]
        return plant.invert(x, target, params), s
