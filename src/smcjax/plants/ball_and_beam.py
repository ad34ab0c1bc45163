"""The ball and beam of Hauser, Sastry and Kokotovic (1992): a ball rolling on a beam whose
angular acceleration is the input (docs/derivations.md, "Ball and beam")."""

import jax.numpy as jnp

from .base import AbstractPlant


class BallAndBeam(AbstractPlant, entry="ball_and_beam"):
    """States ``r`` [m], the ball's position along the beam (the output), ``v`` = r' [m/s],
    the beam's angle ``theta`` [rad] and ``omega`` = theta' [rad/s]; the input u = theta''
    [rad/s^2], the beam's angular acceleration (the beam's torque
    tau = (m r^2 + J + J_b) u + 2 m r r' theta' + m g r cos(theta) makes any u; Hauser,
    Sastry and Kokotovic, IEEE Trans. Automatic Control 37(3), 1992):

        r'' = B (r theta'^2 - g sin(theta)),   theta'' = u + d / G,

    B = m / (m + J_b / R^2) (5/7 for a solid ball). The ball's centrifugal term B r theta'^2
    makes the relative degree ill-defined (u enters r''' through 2 B r theta' u, which
    vanishes at rest); the law's model is the approximate one HSK design on, without it:

        r'''' = F + G u,   F = B g sin(theta) theta'^2,   G = -B g cos(theta),

    relative degree 4 with the chain (r, r', -B g sin(theta), -B g cos(theta) theta')
    (:meth:`output_derivatives`); the neglected term acts on the loop as a state-dependent
    disturbance, small while theta' is. G vanishes with the beam vertical (theta = +-pi/2):
    the law divides by g_min there (:meth:`gain_floor`), and the disturbance d (in r''''
    of the approximate model, as (3.4) puts it) enters theta'' as d / G with the same floor.

    Parameters (registry entry): ``B`` (5/7), ``g`` [m/s^2] (9.81), ``g_min`` (0.5; |G| =
    B g = 7.0 with the beam level). Default x0 = (0.2, 0, 0, 0): the ball 20 cm from the
    pivot, at rest on a level beam.
    """

    def gain_floor(self, params):
        return params.g_min

    def dynamics(self, t, x, u, params, d=0.0):
        r, v, theta, omega = x[0], x[1], x[2], x[3]
        _, G = self.affine_terms(x, params)
        acceleration = params.B * (r * omega**2 - params.g * jnp.sin(theta))
        return jnp.stack([v, acceleration, omega, u + d / self.regularised_gain(G, params)])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def output_derivatives(self, x, params):
        # The approximate model's chain: r'' and r''' without the centrifugal term.
        Bg = params.B * params.g
        return x[0], x[1], -Bg * jnp.sin(x[2]), -Bg * jnp.cos(x[2]) * x[3]

    def affine_terms(self, x, params):
        Bg = params.B * params.g
        return Bg * jnp.sin(x[2]) * x[3] ** 2, -Bg * jnp.cos(x[2])

    def state_derivatives(self):
        return {"v": "r", "omega": "theta"}
