"""The thesis's plants' parameters: NamedTuples of floats with the printed values as defaults.

JAX-free (the NumPy bridge and the scenario schema read them); the JAX plants in
``smcjax.plants`` use the same classes, so each default is written once. Their rules (which
parameters must be positive) are in each plant's registry entry. A new plant may instead give
its defaults inline in its registry entry (:class:`smcjax._spec.registry.PlantInfo`).
"""

from typing import NamedTuple

from .tank import holdable_level


class PendulumParams(NamedTuple):
    """Table 2.1. SI units.

    Attributes
    ----------
    M : cart mass [kg] (1).  m : pendulum mass [kg] (0.1).  I : moment of inertia about the
    centre of mass [kg m^2] (0.006).  l : distance pivot to centre of mass [m] (0.3).
    g : gravity [m/s^2] (9.8).  b : cart friction [N s/m] (0; the reduced model assumes 0).
    g_min : |G| [rad/(s^2 N)] below which the law divides by g_min instead (0.05).
    """

    M: float = 1.0
    m: float = 0.1
    I: float = 0.006
    l: float = 0.3
    g: float = 9.8
    b: float = 0.0
    g_min: float = 0.05


class CartPoleParams(NamedTuple):
    """Table 2.1 plus the optional DC-motor actuator (2.46). SI units.

    The motor constants are public values for a Quanser IP02 cart; the thesis gives none.
    With ``CartPole(motor=True)`` the input u is the motor voltage V_m [V] and the cart force
    is F = alpha (V_m - Km Kg x' / r_m), alpha = eta_g Kg eta_m Kt / (R_m r_m).
    """

    M: float = 1.0
    m: float = 0.1
    I: float = 0.006
    l: float = 0.3
    g: float = 9.8
    b: float = 0.0
    g_min: float = 0.05
    Kt: float = 0.00767
    Km: float = 0.00767
    Kg: float = 3.71
    r_m: float = 6.35e-3
    R_m: float = 2.6
    eta_g: float = 1.0
    eta_m: float = 1.0


class VanDerPolParams(NamedTuple):
    """(2.47): x1'' = -a x1 + mu (1 - x1^2) x1' + b u, with a = 2, mu = 3, b = 1 (unitless)."""

    a: float = 2.0
    mu: float = 3.0
    b: float = 1.0


class ConicalTankParams(NamedTuple):
    """Table 5.1, in cm and s.

    Attributes
    ----------
    R : top radius of the cone [cm] (17.5).  H : height [cm] (70).
    discharge : outflow coefficient k of (5.5), F_out = discharge sqrt(h) [cm^3/s, h in cm]
        (55; the table's "cm^2/s" is read this way, docs/derivations.md "Conical tank").
    F_in_max : the largest inflow [cm^3/s] (111.111 = Table 5.1's 400 LPH). The highest level
        it can hold is (F_in_max/discharge)^2 = 4.08 cm. The rig's pump is rated 1500 LPH
        (416.667 cm^3/s, up to 57.4 cm); the example scenario uses that value.
    leak : coefficient of an extra outflow leak sqrt(h) [cm^3/s] (0).
    leak_start : time the leak opens [s] (0).
    """

    R: float = 17.5
    H: float = 70.0
    discharge: float = 55.0
    F_in_max: float = 400.0 * 1000.0 / 3600.0
    leak: float = 0.0
    leak_start: float = 0.0

    @property
    def max_holdable_level(self) -> float:
        """The highest level the largest inflow can hold without a leak,
        min(H, (F_in_max/discharge)^2): inflow equals outflow (5.5) there."""
        return holdable_level(self, leak=False)
