"""Nonsingular fast terminal SMC (Yang and Yang 2011; beyond the thesis: docs/derivations.md,
"Nonsingular fast terminal SMC")."""

import equinox as eqx

from ..sliding import fast_terminal_equivalent, fast_terminal_surface, terminal_slope
from .base import error_signals
from .discretisation import AbstractSignLaw


class FastTerminal(AbstractSignLaw, entry="fast_terminal"):
    """s = e + c |e|^rho sign(e) + Phi(e')/beta, Phi as the terminal law's, 1 < gamma < 2, rho > 1.

    s' = e' (1 + c rho |e|^(rho - 1)) + Phi'(e') e''/beta. The law demands
    e''* = -beta (1 + c rho |e|^(rho - 1)) e'/Phi'(e') - k sw(s), i.e.
    y''* = y_d'' + beta (1 + c rho |e|^(rho - 1)) e'/Phi'(e') + k sw(s), so that
    s' = -(k/beta) Phi'(e') sw(s), the terminal law's reaching law. On s = 0 (eps = 0),
    e' = -(beta (|e| + c |e|^rho))^(1/gamma) sign(e): finite-time near e = 0 as the terminal
    surface, and for rho > gamma faster than linear far from it. ``alpha`` is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        g = gains
        return fast_terminal_surface(
            sig.e, sig.de, g["beta"], g["gamma"], g["c"], g["rho"], g["eps"]
        )

    def control(self, t, x, state, gains, plant, params, reference):
        g = gains
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        equivalent = g["beta"] * fast_terminal_equivalent(
            sig.e, sig.de, g["gamma"], g["c"], g["rho"], g["eps"]
        )
        # s' = -(k / beta) Phi'(e') sw(s): the implicit step's height.
        sw = self.switch(
            s, lambda: (g["k"] / g["beta"] * terminal_slope(sig.de, g["gamma"], g["eps"]), 0.0)
        )
        target = sig.ref[2] + equivalent + g["k"] * sw
        return plant.invert(x, target, params), s
