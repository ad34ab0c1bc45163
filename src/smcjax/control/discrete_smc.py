"""Discrete-time SMC with Gao's reaching law (Gao, Wang and Homaifa 1995; beyond the thesis:
docs/derivations.md, "Discrete-time SMC")."""

import equinox as eqx

from ..sliding import exponential, linear_surface
from .base import error_signals
from .discretisation import AbstractSignLaw


class DiscreteSMC(AbstractSignLaw, entry="discrete_smc"):
    """s = e' + lam e (2.7) at the samples, s_(k+1) = (1 - q T) s_k - eps T sw(s_k), 0 < q T < 1.

    Over a sample with u held (and F, G, y_d'' taken constant), e'' is a constant b and
    s_(k+1) = s_k + T (lam e'_k + b (1 + lam T/2)). The law demands the b that gives Gao's law,
    b = -(q s_k + eps sw(s_k) + lam e'_k) / (1 + lam T/2), i.e.

        y''* = y_d'' + (lam e' + q s + eps sw(s)) / (1 + lam T/2):

    exact on a double integrator, to O(T^2) per sample otherwise; 1-SMC's demand as T -> 0.
    With sign, s reaches the band |s| < eps T in finitely many samples and stays there.
    Runs in mode ``sampled`` only (``sample_time`` is the loop's). ``alpha`` is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sign")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return linear_surface(sig.e, sig.de, gains["lam"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        if self.sample_time is None or not self.sample_time > 0:
            raise ValueError("discrete_smc is a sampled law: give it the loop's sample_time")
        lam, q, eps = gains["lam"], gains["q"], gains["eps"]
        sw = self.switch(s, lambda: (eps, -q * s))
        hold = 1.0 + 0.5 * lam * self.sample_time
        target = sig.ref[2] + (lam * sig.de - exponential(s, sw, eps, q)) / hold
        return plant.invert(x, target, params), s
