"""Levant's arbitrary-order quasi-continuous sliding mode on the output error (beyond the
thesis; docs/derivations.md, "Higher-order sliding modes")."""

import equinox as eqx

from ..sliding import quasi_continuous
from .base import AbstractController, error_signals


class HOSM(AbstractController, entry="hosm"):
    """e^(r)* = -k Psi_(r-1,r)(e, e', ..., e^(r-1)), k > 0, r the plant's relative degree (1-4).

    The sliding variable is the error, sigma = e, of the plant's relative degree r: the law
    demands y^(r)* = y_d^(r) + k Psi_(r-1,r), with Levant's quasi-continuous ratio and his
    coefficients (``smcjax.sliding.QUASI_CONTINUOUS_BETAS``; docs/derivations.md gives the
    laws written out): r = 1 is the relay e'* = -k sign(e), r = 2 is ``quasi_continuous``.
    For a large enough k against |d| <= C (k > C is necessary) e, ..., e^(r-1) reach zero in
    finite time; a sampled or fixed-step loop holds |e^(i)| = O(dt^(r-i)). u is continuous
    except on the r-sliding set. ``alpha``, ``switching`` and ``boundary`` are not used.
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")  # not read
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return sig.e

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        lam = gains["lam"]
        scaled = tuple(de / lam**i for i, de in enumerate(sig.errors))
        law = quasi_continuous(scaled, gains["k"])
        target = sig.ref[plant.relative_degree] - law
        return plant.invert(x, target, params), sig.e
