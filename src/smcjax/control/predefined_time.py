"""Predefined-time SMC: the reaching time's bound is a gain (Sanchez-Torres et al. 2018; beyond
the thesis: docs/derivations.md, "Predefined-time SMC")."""

import equinox as eqx

from ..sliding import linear_surface, predefined_time, predefined_time_height
from .base import error_signals
from .discretisation import AbstractSignLaw


class PredefinedTime(AbstractSignLaw, entry="predefined_time"):
    """s = e' + lam e (2.7), s' = -(1/(p Tc)) exp(|s|^p) |s|^(1 - p) sw(s), 0 < p < 1.

    The law demands y''* = y_d'' + lam e' + (1/(p Tc)) exp(|s|^p) |s|^(1 - p) sw(s). With
    sign, s reaches zero at Tc (1 - exp(-|s(0)|^p)), below Tc from any s(0): the bound is the
    gain Tc itself. ``alpha`` is not used.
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
        Tc, p = gains["Tc"], gains["p"]
        sw = self.switch(s, lambda: (predefined_time_height(s, Tc, p), 0.0))
        target = sig.ref[2] + gains["lam"] * sig.de - predefined_time(s, sw, Tc, p)
        return plant.invert(x, target, params), s
