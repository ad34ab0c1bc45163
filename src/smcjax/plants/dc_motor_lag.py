"""A DC motor turning an arm against gravity, its armature current lagging the voltage: the
built-in plant of relative degree 3 (beyond the thesis)."""

from typing import NamedTuple

import jax.numpy as jnp

from .base import AbstractPlant


class MotorLagCoefficients(NamedTuple):
    """The ratios of dc_motor_lag's parameters its equations use (``DCMotorLag.prepare``)."""

    torque: object  # K / J
    friction: object  # b / J
    gravity: object  # mgl / J
    resistance: object  # R / L
    emf: object  # K / L
    inductance: object  # 1 / L
    disturbance: object  # J / K: d in theta''' is (J L / K) d volts, i' += (J / K) d
    gain: object  # G = K / (J L)


def _coefficients(p) -> MotorLagCoefficients:
    if isinstance(p, MotorLagCoefficients):
        return p
    return MotorLagCoefficients(
        torque=p.K / p.J,
        friction=p.b / p.J,
        gravity=p.mgl / p.J,
        resistance=p.R / p.L,
        emf=p.K / p.L,
        inductance=1.0 / p.L,
        disturbance=p.J / p.K,
        gain=p.K / (p.J * p.L),
    )


class DCMotorLag(AbstractPlant, entry="dc_motor_lag"):
    """States ``theta`` [rad] (the arm's angle, 0 hanging down, the output), ``omega``
    [rad/s] and the armature current ``i`` [A]; the input u is the armature voltage [V]:

        theta' = omega
        J omega' = K i - b omega - mgl sin(theta)
        L i' = u - R i - K omega.

    u reaches theta through the current's lag L/R and the inertia: relative degree 3. With
    a = omega' = (K i - b omega - mgl sin(theta)) / J,

        theta''' = (K i' - b a - mgl cos(theta) omega) / J = F + G u,
        F = -(K / J) (R i + K omega) / L - (b / J) a - (mgl / J) cos(theta) omega,
        G = K / (J L),

    which never vanishes. The disturbance d, in theta''' as (3.4) puts it, enters the
    current's equation as i' += (J / K) d: a voltage disturbance (J L / K) d. The law reads
    (theta, omega, a) (:meth:`output_derivatives`).

    Parameters (registry entry): ``J`` inertia [kg m^2] (0.01), ``b`` viscous friction
    [N m s] (0.1), ``K`` torque and back-EMF constant [N m/A] (0.05), ``R`` resistance [ohm]
    (1), ``L`` inductance [H] (0.05: a 50 ms current lag), ``mgl`` the arm's gravity torque
    [N m] (0.05). Default x0 = (0, 0, 0), at rest hanging down. The ratios above are computed
    once per rollout (:meth:`prepare`).
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = K / (J L) never vanishes

    def prepare(self, params):
        return _coefficients(params)

    def _acceleration(self, x, c):
        return c.torque * x[2] - c.friction * x[1] - c.gravity * jnp.sin(x[0])

    def dynamics(self, t, x, u, params, d=0.0):
        c = _coefficients(params)
        current = c.inductance * u - c.resistance * x[2] - c.emf * x[1] + c.disturbance * d
        return jnp.stack([x[1], self._acceleration(x, c), current])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def output_derivatives(self, x, params):
        return x[0], x[1], self._acceleration(x, _coefficients(params))

    def affine_terms(self, x, params):
        c = _coefficients(params)
        theta, omega, current = x[0], x[1], x[2]
        F = (
            -c.torque * (c.resistance * current + c.emf * omega)
            - c.friction * self._acceleration(x, c)
            - c.gravity * jnp.cos(theta) * omega
        )
        return F, c.gain + 0.0 * theta
