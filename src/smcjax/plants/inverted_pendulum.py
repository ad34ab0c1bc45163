"""The inverted pendulum: the theta-subsystem of the cart-pole (2.45, corrected)."""

from .._spec.parameters import PendulumParams as PendulumParams
from ._cart_pole_equations import theta_affine_terms
from .base import AbstractNormalFormPlant


class InvertedPendulum(AbstractNormalFormPlant, entry="inverted_pendulum"):
    """Reduced pendulum model, states ``theta`` [rad] (0 upright) and ``omega`` [rad/s].

    theta'' = [(M+m) m g l sin th - m^2 l^2 th'^2 sin th cos th - m l cos th u]
              / [(M+m)(I+m l^2) - m^2 l^2 cos^2 th] + d(t)

    exact for the cart-pole with b = 0, whatever the cart does (docs/derivations.md, "Pendulum"). u
    is the cart force [N]. G = -m l cos(theta)/D vanishes at theta = +-pi/2: every swing-up from
    hanging (theta = pi) crosses it; that is the "singularity" of Table 4.1. Default x0 = (pi/60,
    0), the stabilisation case (3 degrees from upright).

    The dynamics are theta'' = F + G u + d with the law's own affine terms (the normal form),
    so that the first Runge-Kutta stage at a sample shares the law's sin, cos and divides at
    that state; the same theta'' as the cart-pole's (2.44) with b = 0 to rounding.
    """

    def gain_floor(self, params):
        return params.g_min

    def affine_terms(self, x, params):
        return theta_affine_terms(0.0, x[0], x[1], params._replace(b=0.0))
