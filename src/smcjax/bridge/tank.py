"""The conical tank of (5.1)-(5.7) in plain Python floats: the NumPy mirror of the JAX model.

The integrated state is the volume V [cm^3], not the level, because the level equation (5.7),
h' = (F_in - discharge sqrt(h)) / A(h), is singular at an empty tank while

    V' = F_in - discharge sqrt(h) - [t >= leak_start] leak sqrt(h)                  (5.4)-(5.6)

is regular there. With the cone's geometry (5.1)-(5.3), r/h = R/H:

    V(h) = pi R^2 h^3 / (3 H^2),   h(V) = cbrt(3 H^2 V / (pi R^2)),   A(h) = pi R^2 h^2 / H^2.

Scalars are Python floats (IEEE float64) and :mod:`math`, which is several times faster than
NumPy for one value at a time; the formulas and their order follow the JAX core so that the
two agree to rounding (``tests/bridge/test_parity.py``).
"""

from __future__ import annotations

import math

from .gains import TankParams


def level_from_volume(volume: float, plant: TankParams) -> float:
    """h(V) = cbrt(3 H^2 V / (pi R^2)) for V > 0, else 0 [cm]."""
    if volume > 0.0:
        return math.cbrt(3.0 * plant.H**2 * volume / (math.pi * plant.R**2))
    return 0.0


def volume_from_level(level: float, plant: TankParams) -> float:
    """V(h) = pi R^2 h^3 / (3 H^2) [cm^3] (the cone below the level h)."""
    return math.pi * plant.R**2 * level**3 / (3.0 * plant.H**2)


def surface_area(level: float, plant: TankParams) -> float:
    """A(h) = pi R^2 h^2 / H^2 [cm^2], the free surface at level h (5.1)-(5.3)."""
    return math.pi * plant.R**2 * level**2 / plant.H**2


def sqrt0(level: float) -> float:
    """sqrt(h) for h > 0, else 0: the outflow of (5.5) stops at an empty tank."""
    return math.sqrt(level) if level > 0.0 else 0.0


def volume_rate(t: float, volume: float, inflow: float, plant: TankParams) -> float:
    """V' = u - discharge sqrt(h) - [t >= leak_start] leak sqrt(h) (5.4)-(5.6) [cm^3/s].

    ``inflow`` is clipped to the pump's range [0, F_in_max], as the JAX plant does.
    """
    u = min(max(inflow, 0.0), plant.F_in_max)
    root = sqrt0(level_from_volume(volume, plant))
    leak = plant.leak if t >= plant.leak_start else 0.0
    return u - (plant.discharge + leak) * root


def rk4_step(t: float, volume: float, inflow: float, dt: float, plant: TankParams) -> float:
    """One classic fourth-order Runge-Kutta step of size ``dt`` on V with the inflow held."""
    half = 0.5 * dt
    k1 = volume_rate(t, volume, inflow, plant)
    k2 = volume_rate(t + half, volume + half * k1, inflow, plant)
    k3 = volume_rate(t + half, volume + half * k2, inflow, plant)
    k4 = volume_rate(t + dt, volume + dt * k3, inflow, plant)
    return volume + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def affine_terms(level: float, plant: TankParams) -> tuple[float, float]:
    """``(F, G)`` of the level's model y' = F + G u at level h: F = -discharge sqrt(h) / A(h),
    G = 1 / A(h) (5.7), on ``plant`` (the law's model: no leak), as the JAX core's
    ``ConicalTank.affine_terms`` computes them (no model floor; a level at or below an empty
    tank is 0, where F = -inf and G = inf).

    The estimators' model input y'^ = F + G u and the ESO compensation u - f^ / G use them
    (``smcjax.bridge.feedback``).
    """
    h = 0.0 if level <= 0.0 else level  # a NaN stays NaN
    area = h**2 * (math.pi * plant.R**2 / plant.H**2)
    if not area > 0.0:
        return (math.nan, math.nan) if math.isnan(area) else (-math.inf, math.inf)
    inverse = 1.0 / area
    return -plant.discharge * sqrt0(h) * inverse, inverse
