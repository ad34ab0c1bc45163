"""Magnetic levitation: a steel ball held below an electromagnet by the coil's pull, the input
the coil current squared (docs/derivations.md, "Magnetic levitation")."""

import jax.numpy as jnp

from .base import AbstractNormalFormPlant


class MagneticLevitation(AbstractNormalFormPlant, entry="magnetic_levitation"):
    """States ``x`` [m], the gap from the coil's face down to the ball (the output), and
    ``v`` = x' [m/s]; the input u = i^2 [A^2], the coil current squared:

        m x'' = m g - b x' - c u / (a + x)^2,

    so F = g - (b/m) v and G = -c / (m (a + x)^2) < 0 (``input_sign`` -1): a larger current
    pulls the ball up, and G never vanishes at a finite gap. The force of the coil's
    inductance L(x) = L1 + L0 a / (a + x) (Khalil, *Nonlinear Systems*, 3rd ed., Exercise
    1.18) is -(L0 a / 2) i^2 / (a + x)^2, i.e. c = L0 a / 2; with a = 0 and c fixed it is the
    inverse-square law m x'' = m g - c (i / x)^2 of the classical laboratory rig (Wong, IEEE
    Trans. Education 29(4), 1986). A coil can only pull: u = i^2 >= 0 is the plant's input
    range (:meth:`input_bounds`), and a law demanding a push gets u = 0, free fall.

    Parameters (registry entry): ``m`` ball mass [kg] (0.05), ``c`` coil constant
    [N m^2/A^2] (1e-4), ``a`` the inductance's length scale [m] (0: the inverse square),
    ``b`` viscous friction [N s/m] (0), ``g`` [m/s^2] (9.81). Default x0 = (0.012, 0): at
    rest 12 mm below the coil; at a gap x the current squared that holds the ball is
    m g (a + x)^2 / c (0.49 A^2 at 10 mm).
    """

    def gain_floor(self, params):
        return jnp.asarray(0.0)  # |G| = c / (m (a + x)^2) > 0 at every finite gap

    def affine_terms(self, x, params):
        pull = params.c / (params.m * (params.a + x[0]) ** 2)
        return params.g - (params.b / params.m) * x[1], -pull

    def input_bounds(self, params):
        # The coil attracts whatever the current's direction: u = i^2 cannot be negative.
        return jnp.asarray(0.0), jnp.asarray(jnp.inf)
