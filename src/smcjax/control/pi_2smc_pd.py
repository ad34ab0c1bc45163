"""Chapter 4's PI-2SMC with a PD-surface SMC "connected as negative feedback"."""

import equinox as eqx

from ..sliding import first_order_pd, pd_surface, pi_surface
from .base import AbstractIntegralController, error_signals
from .pi_2smc import pi_2smc_target


class PI2SMCWithPD(AbstractIntegralController, entry="pi_2smc_pd"):
    """A blend of the PI-2SMC and PD-SMC demands on y''.

    The thesis describes the structure only in words (docs/derivations.md, "The laws"). smcjax's
    precise reading: the PD-SMC on s_pd = c e + e' (4.7) with the law (4.13), s_pd' = -k1 s_pd -
    eps1 |s_pd|^alpha sw(s_pd), demands y''_pd = y_d'' + c e' + k1 s_pd + eps1 |s_pd|^alpha
    sw(s_pd) ((4.9)-(4.10), (4.10) read with one bracket); the PI-2SMC demands y''_pi (4.5). The
    combined law applies

        y''* = (1 - blend) y''_pi + blend y''_pd,

    so the PD loop feeds back the velocity error that makes the PI-2SMC overshoot, and
    ``blend = 0`` is PI-2SMC alone (Table 4.1's comparison). With an exact model,
    e'' = (1 - blend) e''_pi + blend e''_pd exactly. The reported s is the PI surface.
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05
    blend: float = 0.5

    def surface(self, sig, state, gains):
        return pi_surface(sig.e, state, gains["Kp"], gains["Ki"])

    def pd_target(self, sig, gains):
        s_pd = pd_surface(sig.e, sig.de, gains["c"])
        law = first_order_pd(s_pd, self.sw(s_pd), gains["k1"], gains["eps1"], self.alpha)
        return sig.ref[2] + gains["c"] * sig.de - law

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        target_pi, s = pi_2smc_target(sig, state, gains, self)
        target = (1.0 - self.blend) * target_pi + self.blend * self.pd_target(sig, gains)
        return plant.invert(x, target, params), s
