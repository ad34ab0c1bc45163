"""Chapter 4's second-order SMC on a PI surface (4.1)-(4.6), (4.12)."""

import equinox as eqx

from ..sliding import pi_surface, second_order
from .base import AbstractIntegralController, error_signals


def pi_2smc_target(sig, state, gains, controller):
    """The y''* that makes s = Kp e + Ki int e obey the second-order law (4.12).

    s' = Kp e' + Ki e and s'' = Kp (y_d'' - y'') + Ki e' (4.2)-(4.4), so
    y''* = y_d'' + (Ki e' - law(s, s')) / Kp. Returns ``(target, s)``.
    """
    s = pi_surface(sig.e, state, gains["Kp"], gains["Ki"])
    ds = gains["Kp"] * sig.de + gains["Ki"] * sig.e
    law = second_order(
        s,
        ds,
        controller.sw(s),
        controller.sw(ds),
        gains["k1"],
        gains["k2"],
        gains["eps1"],
        gains["eps2"],
        controller.alpha,
    )
    return sig.ref[2] + (gains["Ki"] * sig.de - law) / gains["Kp"], s


class PI2SMC(AbstractIntegralController, entry="pi_2smc"):
    """s'' = -k1 s' - k2 s - eps1 |s|^alpha sw(s) - eps2 |s|^alpha sw(s') on s = Kp e + Ki int e.

    The PI surface has relative degree 2 on a second-order plant, so the law is imposed on s''.
    (4.6) is mis-parenthesised in print, read with one bracket it is minus the law (4.5) gives, and
    it uses sign|s'| (always +1 or 0); the derivation above uses sign(s') (docs/derivations.md,
    "Switching functions and reaching laws"). Chapter 4's gains Kp = 2, Ki = 125, K1 = 125, K2 =
    95, eta = 5 are read as k1, k2 and eps1 = eps2 = eta.
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return pi_surface(sig.e, state, gains["Kp"], gains["Ki"])

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        target, s = pi_2smc_target(sig, state, gains, self)
        return plant.invert(x, target, params), s
