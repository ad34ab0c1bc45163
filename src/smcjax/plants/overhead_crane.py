"""The overhead crane: a cart driven by a force, a point load swinging below it on a rope of
fixed length (docs/derivations.md, "Overhead crane")."""

import jax.numpy as jnp

from .base import AbstractPlant


class OverheadCrane(AbstractPlant, entry="overhead_crane"):
    """States ``x`` [m] (the cart's position, the output), ``v`` = x' [m/s], the rope's angle
    ``theta`` [rad] from the downward vertical and ``omega`` = theta' [rad/s]; the input u is
    the force on the cart [N]. Lagrange's equations of the cart (mass M) and the point load
    (mass m) on a massless rope of length l, without friction,

        (M + m) x'' + m l (theta'' cos(theta) - theta'^2 sin(theta)) = u
        x'' cos(theta) + l theta'' + g sin(theta) = 0,

    solved for the accelerations with D = M + m sin^2(theta):

        x''     = f1 + b1 u,  f1 = m sin(theta) (l theta'^2 + g cos(theta)) / D,  b1 = 1/D,
        theta'' = f2 + b2 u,  f2 = -sin(theta) (m l theta'^2 cos(theta) + (M + m) g) / (l D),
                              b2 = -cos(theta) / (l D).

    Underactuated: one input for two degrees of freedom. The controlled output is x, of
    relative degree 2 with (F, G) = (f1, b1) (G = 1/D never vanishes), so any law of smcjax
    moves the cart; the plant declares its two subsystems, the cart (x, v) and the swing
    (theta, omega), with their (f_i, b_i) (:meth:`subsystem_terms`), which the
    hierarchical law ``hierarchical_smc`` reads to damp the swing as well. The disturbance d,
    in x'' as (3.4) puts it, is the force D d on the cart: theta'' gets b2 D d with it.

    Parameters (registry entry): ``M`` cart mass [kg] (1), ``m`` load mass [kg] (0.5), ``l``
    rope length [m] (1), ``g`` [m/s^2] (9.81). Default x0 = (0, 0, 0, 0).
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = 1 / (M + m sin^2 theta) never vanishes

    def subsystem_terms(self, x, params):
        """``((f1, b1), (f2, b2))``: x'' = f1 + b1 u, theta'' = f2 + b2 u (docstring)."""
        M, m, l, g = params.M, params.m, params.l, params.g
        sin, cos, omega = jnp.sin(x[2]), jnp.cos(x[2]), x[3]
        inverse = 1.0 / (M + m * sin**2)
        f1 = m * sin * (l * omega**2 + g * cos) * inverse
        f2 = -sin * (m * l * omega**2 * cos + (M + m) * g) * inverse / l
        return (f1, inverse), (f2, -cos * inverse / l)

    def dynamics(self, t, x, u, params, d=0.0):
        (f1, b1), (f2, b2) = self.subsystem_terms(x, params)
        force = u + d / b1  # d in x'' is the force D d on the cart
        return jnp.stack([x[1], f1 + b1 * force, x[3], f2 + b2 * force])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def affine_terms(self, x, params):
        return self.subsystem_terms(x, params)[0]

    def state_derivatives(self):
        return {"v": "x", "omega": "theta"}

    def energy(self, x, params):
        """Kinetic plus potential energy (the load's height from the pivot): conserved when
        u = d = 0."""
        M, m, l, g = params.M, params.m, params.l, params.g
        v, theta, omega = x[1], x[2], x[3]
        kinetic = 0.5 * (M + m) * v**2 + m * l * v * omega * jnp.cos(theta)
        return kinetic + 0.5 * m * l**2 * omega**2 - m * g * l * jnp.cos(theta)
