"""A DC motor turning an arm against gravity, its armature current lagging the voltage: the
built-in plant of relative degree 3 (beyond the thesis)."""

import jax.numpy as jnp

from .base import AbstractPlant


class DCMotorLag(AbstractPlant, entry="dc_motor_lag"):
    """States ``theta`` [rad] (the arm's angle, 0 hanging down, the output), ``omega``
    [rad/s] and the armature current ``i`` [A]; the input u is the armature voltage [V]:

        theta' = omega
        J omega' = K i - b omega - mgl sin(theta)
        L i' = u - R i - K omega.

    u reaches theta through the current's lag L/R and the inertia: relative degree 3. With
    a = omega' = (K i - b omega - mgl sin(theta)) / J,

        theta''' = (K i' - b a - mgl cos(theta) omega) / J = F + G u,
        F = -(K / (J L)) (R i + K omega) - (b / J) a - (mgl / J) cos(theta) omega,
        G = K / (J L),

    which never vanishes. The disturbance d, in theta''' as (3.4) puts it, enters the
    current's equation as i' += (J / K) d: a voltage disturbance (J L / K) d.

    Parameters (registry entry): ``J`` inertia [kg m^2] (0.01), ``b`` viscous friction
    [N m s] (0.1), ``K`` torque and back-EMF constant [N m/A] (0.05), ``R`` resistance [ohm]
    (1), ``L`` inductance [H] (0.05: a 50 ms current lag), ``mgl`` the arm's gravity torque
    [N m] (0.05). Default x0 = (0, 0, 0), at rest hanging down.
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = K / (J L) never vanishes

    def _acceleration(self, x, params):
        p = params
        return (p.K * x[2] - p.b * x[1] - p.mgl * jnp.sin(x[0])) / p.J

    def dynamics(self, t, x, u, params, d=0.0):
        p = params
        current = (u - p.R * x[2] - p.K * x[1]) / p.L + (p.J / p.K) * d
        return jnp.stack([x[1], self._acceleration(x, params), current])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def output_derivatives(self, x, params):
        return x[0], x[1], self._acceleration(x, params)

    def affine_terms(self, x, params):
        p = params
        theta, omega, current = x[0], x[1], x[2]
        gain = p.K / (p.J * p.L)
        F = (
            -gain * (p.R * current + p.K * omega)
            - (p.b / p.J) * self._acceleration(x, params)
            - (p.mgl / p.J) * jnp.cos(theta) * omega
        )
        return F, gain + 0.0 * theta
