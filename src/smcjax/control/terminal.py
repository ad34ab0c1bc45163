"""Nonsingular terminal sliding mode: finite-time convergence of e (beyond the thesis;
docs/derivations.md, "Nonsingular terminal SMC")."""

import equinox as eqx

from ..sliding import nonsingular_terminal_surface, terminal_equivalent, terminal_slope
from .base import error_signals
from .discretisation import AbstractSignLaw


class Terminal(AbstractSignLaw, entry="terminal"):
    """s = e + Phi(e') / beta with Phi(e') = e' (e'^2 + eps^2)^((gamma - 1)/2), 1 < gamma < 2.

    s' = e' + Phi'(e') e'' / beta. The law demands e''* = -beta e' / Phi'(e') - k sw(s),
    i.e. y''* = y_d'' + beta e' / Phi'(e') + k sw(s), so that

        s' = -(k / beta) Phi'(e') sw(s),

    the nonsingular terminal law (with eps = 0, Phi'(e') = gamma |e'|^(gamma - 1)). On s = 0
    and eps = 0, e' = -(beta |e|)^(1/gamma) sign(e), which reaches e = 0 at
    T = gamma / (gamma - 1) |e0|^(1 - 1/gamma) / beta^(1/gamma). ``eps`` is the width in e'
    of the smoothing that keeps the law differentiable; with it a fixed-step rollout keeps
    decaying to e = 0, where with eps = 0 the step's error on the non-Lipschitz equivalent
    term lets e creep away again (docs/derivations.md, "Nonsingular terminal SMC", measures
    both).
    ``alpha`` is not used.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return nonsingular_terminal_surface(
            sig.e, sig.de, gains["beta"], gains["gamma"], gains["eps"]
        )

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        equivalent = gains["beta"] * terminal_equivalent(sig.de, gains["gamma"], gains["eps"])
        # s' = -(k / beta) Phi'(e') sw(s): the implicit step's height.
        g = gains
        sw = self.switch(
            s, lambda: (g["k"] / g["beta"] * terminal_slope(sig.de, g["gamma"], g["eps"]), 0.0)
        )
        target = sig.ref[2] + equivalent + gains["k"] * sw
        return plant.invert(x, target, params), s
