"""The thesis's proposed PID-SMC with the power-rate exponential reaching law (3.19)."""

import equinox as eqx

from ..sliding import pid_surface, power_rate, power_rate_exponential
from .base import AbstractIntegralController, error_signals
from .discretisation import AbstractSignLaw


class PIDSMC(AbstractIntegralController, AbstractSignLaw, entry="pid_smc"):
    """s = Kp e + Kd e' + Ki int e (3.6) with s' = -k s - ksc |s|^alpha sw(s) (3.16).

    From (3.18), Ki e + Kp e' + Kd (y_d'' - F - G u) = -k s - ksc |s|^alpha sw(s), so

        u = (Kd G)^-1 [Ki e + Kp e' + Kd (y_d'' - F) + k s + ksc |s|^alpha sw(s)]

    without the leading minus printed in (3.19), (3.32), (3.33) (docs/derivations.md, "The laws").
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return pid_surface(sig.e, sig.de, state, gains["Kp"], gains["Ki"], gains["Kd"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        # (height, drift) = (ksc |s|^alpha, -k s), for the implicit step only.
        sw = self.switch(
            s, lambda: (-power_rate(s, 1.0, gains["ksc"], self.alpha), -gains["k"] * s)
        )
        law = power_rate_exponential(s, sw, gains["k"], gains["ksc"], self.alpha)
        target = sig.ref[2] + (gains["Ki"] * sig.e + gains["Kp"] * sig.de - law) / gains["Kd"]
        return plant.invert(x, target, params), s
