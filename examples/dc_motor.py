"""A user's own plant: a DC motor turning an arm against gravity, position loop.

The armature inductance is neglected (its time constant is far below the mechanics'), so the
current is i = (u - K omega) / R and the arm obeys

    J theta'' = -b theta' + K i - m g l sin(theta)
    theta''   = F + G u,   F = -(b/J + K^2/(J R)) theta' - (m g l / J) sin(theta),
                           G = K / (J R),

with u the armature voltage [V] and theta the arm angle [rad] (0 hanging down). The state is
the normal form (theta, theta'), so ``ControlAffine`` derives the dynamics from F and G.
``dc_motor_user_plant.toml`` beside this file names the plant ``"dc_motor:plant"``; smcjax's
built-in ``dc_motor`` (``smcjax.plants.DCMotor``) is the same plant, which
``dc_motor_position.toml`` names. Registered from Python (``sj.register_plant(plant)``) its
name is ``my_dc_motor``, beside the built-in's.
"""

from typing import NamedTuple

import jax.numpy as jnp

import smcjax as sj


class MotorParams(NamedTuple):
    """J: arm and rotor inertia [kg m^2]. b: viscous friction [N m s]. K: torque and back-EMF
    constant [N m/A]. R: armature resistance [ohm]. mgl: the arm's gravity torque [N m]."""

    J: float = 0.01
    b: float = 0.1
    K: float = 0.05
    R: float = 1.0
    mgl: float = 0.05


class MotorTerms(NamedTuple):
    """The coefficients of theta'' = F + G u: F = -(damping theta' + gravity sin(theta))."""

    damping: float
    gravity: float
    gain: float


def terms(p):
    """The coefficients, computed once per rollout (``prepare``), not at every step."""
    return MotorTerms(
        damping=p.b / p.J + p.K**2 / (p.J * p.R), gravity=p.mgl / p.J, gain=p.K / (p.J * p.R)
    )


def affine_terms(x, c):
    """(F, G) of theta'' = F + G u, from the coefficients ``c = terms(p)``."""
    return -(c.damping * x[1] + c.gravity * jnp.sin(x[0])), c.gain


plant = sj.plants.ControlAffine(
    affine_terms,
    name="my_dc_motor",
    states=("theta", "omega"),
    params=MotorParams(),
    x0=(0.0, 0.0),
    prepare=terms,
)
