"""Levant's quasi-continuous second-order sliding mode on the output error (beyond the thesis;
docs/derivations.md, "Higher-order sliding modes")."""

import equinox as eqx

from ..sliding import quasi_continuous
from .base import AbstractController, error_signals


class QuasiContinuous(AbstractController, entry="quasi_continuous"):
    """e''* = -k (e' + |e|^(1/2) sign(e)) / (|e'| + |e|^(1/2)), k > 0, relative degree 2.

    The sliding variable is the error, sigma = e: the law demands
    y''* = y_d'' + k (e' + |e|^(1/2) sign(e)) / (|e'| + |e|^(1/2)) (0 at e = e' = 0). Its
    ratio lies in [-1, 1] and is continuous everywhere but at e = e' = 0, so u is continuous
    except on the 2-sliding set itself, where the twisting algorithm switches on every
    crossing of e = 0 and of e' = 0. For a large enough k against |d| <= C (k > C is
    necessary) e and e' reach zero in finite time; a sampled or fixed-step loop holds
    |e| = O(dt^2). ``alpha``, ``switching`` and ``boundary`` are not used: the law is the
    exact one (``hosm`` of order 2 is the same law).
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")  # not read
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return sig.e

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        law = quasi_continuous((sig.e, sig.de), gains["k"])
        return plant.invert(x, sig.ref[2] - law, params), sig.e
