"""A DC motor turning an arm against gravity, its armature inductance neglected: the
position loop of relative degree 2 (docs/derivations.md, "DC motor"). The user-plant
example ``examples/dc_motor.py`` writes the same plant with ``ControlAffine``."""

from typing import NamedTuple

import jax.numpy as jnp

from .base import AbstractNormalFormPlant


class MotorCoefficients(NamedTuple):
    """The ratios of dc_motor's parameters its equations use (``DCMotor.prepare``)."""

    damping: object  # b/J + K^2/(J R), of omega
    gravity: object  # mgl/J, of sin(theta)
    gain: object  # G = K/(J R)


def _coefficients(p) -> MotorCoefficients:
    if isinstance(p, MotorCoefficients):
        return p
    return MotorCoefficients(
        damping=p.b / p.J + p.K**2 / (p.J * p.R), gravity=p.mgl / p.J, gain=p.K / (p.J * p.R)
    )


class DCMotor(AbstractNormalFormPlant, entry="dc_motor"):
    """States ``theta`` [rad] (the arm's angle, 0 hanging down, the output) and ``omega``
    [rad/s]; the input u is the armature voltage [V]. With the inductance neglected the
    current is i = (u - K omega) / R and

        J theta'' = -b theta' + K i - mgl sin(theta),
        theta'' = F + G u,  F = -(b/J + K^2/(J R)) theta' - (mgl/J) sin(theta),  G = K/(J R),

    G never vanishes. The ratios are computed once per rollout (:meth:`prepare`), as the
    user-plant example's ``terms`` computes them, so that the two give the same numbers.

    Parameters (registry entry): ``J`` inertia [kg m^2] (0.01), ``b`` viscous friction
    [N m s] (0.1), ``K`` torque and back-EMF constant [N m/A] (0.05), ``R`` resistance [ohm]
    (1), ``mgl`` the arm's gravity torque [N m] (0.05). Default x0 = (0, 0).
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # G = K / (J R) never vanishes

    def prepare(self, params):
        return _coefficients(params)

    def affine_terms(self, x, params):
        c = _coefficients(params)
        return -(c.damping * x[1] + c.gravity * jnp.sin(x[0])), c.gain
