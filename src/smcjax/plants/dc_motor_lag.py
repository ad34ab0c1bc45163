"""A DC motor turning an arm against gravity, its armature current lagging the voltage: the
built-in plant of relative degree 3 (beyond the thesis)."""

from typing import NamedTuple

import jax.numpy as jnp

from .base import AbstractNormalFormPlant


class MotorLagCoefficients(NamedTuple):
    """The ratios of dc_motor_lag's parameters its equations use (``DCMotorLag.prepare``)."""

    torque: object  # K / J: a = torque i - friction omega - gravity sin(theta)
    friction: object  # b / J
    gravity: object  # mgl / J
    damping: object  # R / L + b / J, the coefficient of a in F
    velocity: object  # (R b + K^2) / (J L), of omega
    tilt: object  # R mgl / (L J), of sin(theta)
    gain: object  # G = K / (J L)


def _coefficients(p) -> MotorLagCoefficients:
    if isinstance(p, MotorLagCoefficients):
        return p
    return MotorLagCoefficients(
        torque=p.K / p.J,
        friction=p.b / p.J,
        gravity=p.mgl / p.J,
        damping=p.R / p.L + p.b / p.J,
        velocity=(p.R * p.b + p.K**2) / (p.J * p.L),
        tilt=p.R * p.mgl / (p.L * p.J),
        gain=p.K / (p.J * p.L),
    )


class DCMotorLag(AbstractNormalFormPlant, entry="dc_motor_lag"):
    """Displayed states ``theta`` [rad] (the arm's angle, 0 hanging down, the output),
    ``omega`` [rad/s] and the armature current ``i`` [A]; the input u is the armature voltage
    [V]:

        theta' = omega
        J omega' = K i - b omega - mgl sin(theta)
        L i' = u - R i - K omega.

    u reaches theta through the current's lag L/R and the inertia: relative degree 3. The
    integrated state is the normal form (theta, omega, a), a = omega' =
    (K i - b omega - mgl sin(theta)) / J (:meth:`to_state`, :meth:`to_display`), in which

        theta''' = (K i' - b a - mgl cos(theta) omega) / J = F + G u + d,
        F = -(R/L + b/J) a - (R b + K^2)/(J L) omega - (R mgl)/(L J) sin(theta)
            - (mgl/J) cos(theta) omega,
        G = K / (J L),

    after substituting i = (J a + b omega + mgl sin(theta)) / K; G never vanishes. The
    disturbance d is in theta''', as (3.4) puts it: a voltage disturbance (J L / K) d. The law
    reads (theta, omega, a), which a controller with a model of other parameters computes
    from the measured current (:meth:`observed_state`). The ratios above are computed once
    per rollout (:meth:`prepare`), and each RK stage's rate is kept once computed
    (``keep_stages``).

    Parameters (registry entry): ``J`` inertia [kg m^2] (0.01), ``b`` viscous friction
    [N m s] (0.1), ``K`` torque and back-EMF constant [N m/A] (0.05), ``R`` resistance [ohm]
    (1), ``L`` inductance [H] (0.05: a 50 ms current lag), ``mgl`` the arm's gravity torque
    [N m] (0.05). Default x0 = (0, 0, 0), at rest hanging down.
    """

    # Each RK stage's rate kept once computed: without it XLA copied the stage's sine and
    # cosine into each of their consumers, five times the trigonometry per step, and the
    # loop ran 3.6 times slower (benchmarks/README.md).
    keep_stages = True

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = K / (J L) never vanishes

    def prepare(self, params):
        return _coefficients(params)

    def affine_terms(self, x, params):
        c = _coefficients(params)
        theta, omega, a = x[0], x[1], x[2]
        F = (
            -c.damping * a
            - c.velocity * omega
            - c.tilt * jnp.sin(theta)
            - c.gravity * jnp.cos(theta) * omega
        )
        return F, c.gain + 0.0 * theta

    def to_state(self, x_display, params):
        c = _coefficients(params)
        theta, omega, current = x_display[0], x_display[1], x_display[2]
        a = c.torque * current - c.friction * omega - c.gravity * jnp.sin(theta)
        return jnp.stack([theta, omega, a])

    def to_display(self, x, params):
        c = _coefficients(params)
        theta, omega, a = x[..., 0], x[..., 1], x[..., 2]
        current = (a + c.friction * omega + c.gravity * jnp.sin(theta)) / c.torque
        return jnp.stack([theta, omega, current], axis=-1)

    def observed_state(self, x, params, model):
        # The controller measures theta, omega and the current; its model turns them into a.
        return self.to_state(self.to_display(x, params), model)

    def state_derivatives(self):
        return {"omega": "theta"}  # in display coordinates: the current is no derivative
