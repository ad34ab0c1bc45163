"""Equations of motion of the cart-pole, shared by the full and the reduced model.

Conventions (docs/derivations.md, "Pendulum"): x cart position and u force, both positive to the
right; theta from upright, positive leaning right; the pendulum's centre of mass at (x + l sin th,
l cos th). Lagrange's equations with cart friction b:

    (M + m) x'' + b x' + m l th'' cos th - m l th'^2 sin th = u              (2.42)
    (I + m l^2) th'' + m l x'' cos th - m g l sin th = 0                       (2.44, corrected)

Solving this 2x2 system for (x'', th'') gives, with D = (M+m)(I+ml^2) - m^2 l^2 cos^2 th > 0,

    x''  = [(I + m l^2)(u - b x' + m l th'^2 sin th) - m^2 l^2 g sin th cos th] / D
    th'' = [(M + m) m g l sin th - m l cos th (u - b x' + m l th'^2 sin th)] / D

For b = 0 the second line is the reduced model's theta-subsystem: the thesis's (2.45) has the
opposite sign in its denominator, which makes theta = 0 the hanging equilibrium
(docs/derivations.md, section "Pendulum").
"""

import jax.numpy as jnp


def accelerations(v, theta, omega, force, p):
    """Return ``(x'', theta'')`` of the cart-pole under a cart force."""
    s, c = jnp.sin(theta), jnp.cos(theta)
    ml = p.m * p.l
    inertia = p.I + p.m * p.l**2
    det = (p.M + p.m) * inertia - ml**2 * c**2
    rhs_cart = force - p.b * v + ml * omega**2 * s
    x_acc = (inertia * rhs_cart - ml * c * ml * p.g * s) / det
    th_acc = ((p.M + p.m) * ml * p.g * s - ml * c * rhs_cart) / det
    return x_acc, th_acc


def theta_affine_terms(v, theta, omega, p):
    """``(F, G)`` with theta'' = F + G force."""
    s, c = jnp.sin(theta), jnp.cos(theta)
    ml = p.m * p.l
    inertia = p.I + p.m * p.l**2
    det = (p.M + p.m) * inertia - ml**2 * c**2
    F = ((p.M + p.m) * ml * p.g * s - ml * c * (-p.b * v + ml * omega**2 * s)) / det
    G = -ml * c / det
    return F, G
