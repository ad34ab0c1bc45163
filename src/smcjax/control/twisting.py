"""The twisting algorithm: a second-order sliding mode on the output error (beyond the thesis;
docs/derivations.md, "Higher-order sliding modes")."""

import equinox as eqx

from ..sliding import twisting
from .base import AbstractController, error_signals


class Twisting(AbstractController, entry="twisting"):
    """e''* = -r1 sw(e) - r2 sw(e'), r1 > r2 > 0, on a plant of relative degree 2.

    The sliding variable is the error itself, sigma = e, of relative degree 2: from
    e'' = y_d'' - y'' the law demands y''* = y_d'' + r1 sw(e) + r2 sw(e'). With
    ``switching = "sign"`` (the default) this is Levant's twisting algorithm: against a
    disturbance |d| <= C it brings e and e' to zero in finite time when r1 - r2 > C and
    r2 > C (exact model), and a sampled or fixed-step loop holds |e| = O(dt^2),
    |e'| = O(dt). r1 > r2 > 0 is checked at load; the margins over C are the user's, C being
    unknown to the scenario. u is discontinuous (it switches with the signs). sat or tanh make
    it a boundary-layer approximation. ``alpha`` is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sign")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return sig.e

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        law = twisting(self.sw(sig.e), self.sw(sig.de), gains["r1"], gains["r2"])
        return plant.invert(x, sig.ref[2] - law, params), sig.e
