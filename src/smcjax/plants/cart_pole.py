"""The full 4-state cart-pole: smcjax's stand-in for the thesis's SimMechanics model."""

import equinox as eqx
import jax.numpy as jnp

from .._spec.parameters import CartPoleParams as CartPoleParams
from ._cart_pole_equations import accelerations, theta_affine_terms
from .base import AbstractPlant


class CartPole(AbstractPlant, entry="cart_pole"):
    """Cart-pole with states ``x`` [m], ``v`` [m/s], ``theta`` [rad], ``omega`` [rad/s].

    The controlled output is theta. Conventions of docs/derivations.md, "Pendulum" (see
    ``_cart_pole_equations``). With u = 0, b = 0 and d = 0 the energy
    E = (M+m) v^2/2 + m l cos(th) v omega + (I + m l^2) omega^2/2 + m g l cos(th) and the
    horizontal momentum (M+m) v + m l cos(th) omega are conserved. Default x0 = (0, 0, pi/60, 0).
    """

    motor: bool = eqx.field(static=True, default=False)

    def _force_affine(self, v, params):
        """Cart force = a + b u (u a force, or the motor voltage with ``motor=True``)."""
        if not self.motor:
            return 0.0, 1.0
        p = params
        alpha = p.eta_g * p.Kg * p.eta_m * p.Kt / (p.R_m * p.r_m)
        return -alpha * p.Km * p.Kg * v / p.r_m, alpha

    def dynamics(self, t, x, u, params, d=0.0):
        v, theta, omega = x[1], x[2], x[3]
        offset, slope = self._force_affine(v, params)
        x_acc, th_acc = accelerations(v, theta, omega, offset + slope * u, params)
        return jnp.stack([v, x_acc, omega, th_acc + d])

    def output(self, x, params):
        return x[2]

    def output_rate(self, x, params):
        return x[3]

    def gain_floor(self, params):
        return params.g_min

    def affine_terms(self, x, params):
        F, G = theta_affine_terms(x[1], x[2], x[3], params)
        offset, slope = self._force_affine(x[1], params)
        return F + G * offset, G * slope

    @staticmethod
    def energy(x, params):
        """Total mechanical energy [J] (conserved with u = 0, b = 0, d = 0)."""
        p = params
        v, theta, omega = x[..., 1], x[..., 2], x[..., 3]
        c = jnp.cos(theta)
        kinetic = (
            0.5 * (p.M + p.m) * v**2
            + p.m * p.l * c * v * omega
            + 0.5 * (p.I + p.m * p.l**2) * omega**2
        )
        return kinetic + p.m * p.g * p.l * c

    @staticmethod
    def momentum(x, params):
        """Horizontal momentum [kg m/s] (conserved with u = 0, b = 0, d = 0)."""
        p = params
        return (p.M + p.m) * x[..., 1] + p.m * p.l * jnp.cos(x[..., 2]) * x[..., 3]
