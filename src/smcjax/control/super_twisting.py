"""The super-twisting algorithm on the linear surface: a continuous second-order sliding mode
(beyond the thesis; docs/derivations.md, "Super-twisting")."""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ..sliding import linear_surface, super_twisting
from .base import AbstractController, error_signals


class SuperTwisting(AbstractController, entry="super_twisting"):
    """s = e' + lam e (2.7), s' = -k1 |s|^(1/2) sw(s) + v, v' = -k2 sw(s).

    From s' = y_d'' - y'' + lam e' the law demands y''* = y_d'' + lam e' + k1 |s|^(1/2) sw(s)
    - v. The discontinuity acts on v', so u is continuous; with ``switching = "sign"`` this is
    the exact algorithm, which brings s and s' to zero in finite time and holds them there
    against any disturbance d with |d'| <= L when k2 > L and k1 is large enough
    (docs/derivations.md, "Super-twisting", gives the conditions). On s = 0, e' = -lam e: e
    then decays as exp(-lam t), it does not vanish in finite time. sat or tanh make it a
    boundary-layer approximation whose |e| settles near phi L / (k2 lam) (sat), whatever the
    step. ``v`` is the law's state: on s = 0 it equals the disturbance the model lacks.
    ``alpha`` is not used: the exponent is the algorithm's 1/2.
    """

    keep_control = True  # measured: benchmarks/README.md, "Every example scenario"

    state_names: ClassVar[tuple[str, ...]] = ("v",)

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sign")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return linear_surface(sig.e, sig.de, gains["lam"])

    def init_state(self):
        return jnp.zeros(())

    def state_rate(self, sig, s, state, gains):
        return -gains["k2"] * self.sw(s)

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, state, gains)
        law = super_twisting(s, self.sw(s), state, gains["k1"])
        target = sig.ref[2] + gains["lam"] * sig.de - law
        return plant.invert(x, target, params), s

    def windup_direction(self, x, plant, params):
        """du/dv = -1/G: a larger v lowers the demanded y'' (the sign of -G)."""
        _, G = plant.affine_terms(x, params)
        return jnp.where(G >= 0, -1.0, 1.0)
