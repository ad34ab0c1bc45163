"""Fixed-time SMC: the bi-power reaching law on the linear surface (Polyakov 2012; beyond the
thesis: docs/derivations.md, "Fixed-time SMC")."""

import equinox as eqx

from ..sliding import bi_power, linear_surface
from .base import error_signals
from .discretisation import AbstractSignLaw


class FixedTime(AbstractSignLaw, entry="fixed_time"):
    """s = e' + lam e (2.7), s' = -(k1 |s|^p + k2 |s|^q) sw(s), 0 < p < 1 < q.

    The law demands y''* = y_d'' + lam e' + (k1 |s|^p + k2 |s|^q) sw(s). With sign, s reaches
    zero before T_max = 1/(k1 (1 - p)) + 1/(k2 (q - 1)) from any s(0): the |s|^q term brings
    any |s| to 1 within 1/(k2 (q - 1)), the |s|^p term from 1 to 0 within 1/(k1 (1 - p)).
    ``alpha`` is not used.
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
        k1, k2, p, q = gains["k1"], gains["k2"], gains["p"], gains["q"]
        sw = self.switch(s, lambda: (-bi_power(s, 1.0, k1, k2, p, q), 0.0))
        target = sig.ref[2] + gains["lam"] * sig.de - bi_power(s, sw, k1, k2, p, q)
        return plant.invert(x, target, params), s
