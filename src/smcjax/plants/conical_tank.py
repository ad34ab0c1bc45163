"""The conical tank of the thesis's chapter 5, (5.1)-(5.7), integrated in its volume."""

from typing import NamedTuple

import jax.numpy as jnp

from .._sim.cube_root import cbrt
from .._spec.parameters import ConicalTankParams as ConicalTankParams
from .._spec.tank import MODEL_LEVEL_FLOOR, holdable_level, model_level, tank_model_params
from .base import AbstractPlant


class PreparedTank(NamedTuple):
    """A tank's parameters and the geometry's two factors (``ConicalTank.prepare``)."""

    R: object
    H: object
    discharge: object
    F_in_max: object
    leak: object
    leak_start: object
    level_factor: object  # 3 H^2 / (pi R^2): h^3 = level_factor V
    area_factor: object  # pi R^2 / H^2: A(h) = area_factor h^2


def _level_factor(p):
    return p.level_factor if isinstance(p, PreparedTank) else 3.0 * p.H**2 / (jnp.pi * p.R**2)


def _area_factor(p):
    return p.area_factor if isinstance(p, PreparedTank) else jnp.pi * p.R**2 / p.H**2


def _level_from_volume(V, p):
    """h = cbrt(3 H^2 V / (pi R^2)): finite, with a finite gradient guard, at an empty tank.

    The root is ``smcjax._sim.cube_root.cbrt``, which vectorises where XLA's ``cbrt`` is a
    scalar call per element."""
    positive = V > 0.0
    safe_V = jnp.where(positive, V, 1.0)
    return jnp.where(positive, cbrt(safe_V * _level_factor(p)), 0.0)


def _area(h, p):
    """Free-surface area A = pi R^2 h^2 / H^2 (5.1)-(5.3)."""
    return h**2 * _area_factor(p)


def _sqrt0(h):
    positive = h > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, h, 1.0)), 0.0)


class ConicalTank(AbstractPlant, entry="conical_tank"):
    """Displayed state ``h`` [cm]; the integrated state is the volume V [cm^3].

    Mass balance (5.4)-(5.6) in the volume V = pi R^2 h^3 / (3 H^2):

        V' = F_in - discharge sqrt(h) - [t >= leak_start] leak sqrt(h) + A(h) d(t),

    which is regular at an empty tank, whereas (5.7), h' = (F_in - k sqrt h) / A(h), is singular
    there (docs/derivations.md, "Conical tank"). The level rate is h' = V'/A(h), so y' = F + G u
    with F = -(outflow)/A and G = 1/A. The inflow u is limited to [0, F_in_max] by the plant
    itself. Default x0 = (10,) cm.

    The law's inverse (5.9), u = A(h) y'* + discharge sqrt(h), evaluates its model terms at
    max(h, ``model_level_floor``) (``smcjax._spec.tank``, the same definition as the NumPy
    bridge's): read literally it is 0 at an empty tank whatever y'* is, so the law could never
    fill an empty tank. Above the floor (default 1 cm) the inverse is the printed one exactly;
    ``ConicalTank(model_level_floor=0.0)`` is the printed law everywhere.

    Attributes
    ----------
    model_level_floor : float
        The floor of the inverse's model level [cm] (default 1.0).
    """

    # Each stage's rate ends in a cube root's chain: kept, not recomputed (AbstractPlant).
    keep_stages = True

    model_level_floor: float = MODEL_LEVEL_FLOOR

    def level(self, V, params):
        return _level_from_volume(V, params)

    def outflow(self, t, h, params):
        leak_open = jnp.asarray(t, dtype=float) >= params.leak_start
        return (params.discharge + jnp.where(leak_open, params.leak, 0.0)) * _sqrt0(h)

    def dynamics(self, t, x, u, params, d=0.0):
        h = _level_from_volume(x[0], params)
        u = jnp.clip(u, 0.0, params.F_in_max)
        return jnp.stack([u - self.outflow(t, h, params) + _area(h, params) * d])

    def output(self, x, params):
        return _level_from_volume(x[0], params)

    def gain_floor(self, params):
        return jnp.asarray(0.0)

    def affine_terms(self, x, params):
        h = _level_from_volume(x[0], params)
        area = _area(h, params)
        safe_area = jnp.where(area > 0.0, area, 1.0)
        inv_area = jnp.where(area > 0.0, 1.0 / safe_area, jnp.inf)
        # F = -discharge sqrt(h) / A(h) tends to -inf at an empty tank (0 * inf would be NaN).
        F = jnp.where(area > 0.0, -params.discharge * _sqrt0(h) * inv_area, -jnp.inf)
        return F, inv_area

    def invert(self, x, target, params):
        h = model_level(
            _level_from_volume(x[0], params), self.model_level_floor, maximum=jnp.maximum
        )
        return _area(h, params) * target + params.discharge * _sqrt0(h)

    def model_params(self, params):
        return tank_model_params(params)

    def prepare(self, params):
        if isinstance(params, PreparedTank):
            return params
        return PreparedTank(
            **params._asdict(),
            level_factor=_level_factor(params),
            area_factor=_area_factor(params),
        )

    def observed_state(self, x, params, model):
        # The sensor measures the true level h(V; R, H); the controller's model holds the
        # volume pi R_m^2 h^3 / (3 H_m^2) = V (R_m / R)^2 (H / H_m)^2 for it, i.e. V times
        # the ratio of the two level factors (exactly V when the geometry is the true one).
        return x * (_level_factor(params) / _level_factor(model))

    def to_state(self, x_display, params):
        h = jnp.asarray(x_display, dtype=float)[0]
        return jnp.stack([h**3 / _level_factor(params)])

    def to_display(self, x, params):
        return jnp.stack([_level_from_volume(x[0], params)])

    def input_bounds(self, params):
        return jnp.asarray(0.0), jnp.asarray(params.F_in_max, dtype=float)

    def max_holdable_level(self, params) -> float:
        """The highest level the largest inflow can hold: (F_in_max / discharge)^2, <= H."""
        return holdable_level(params, leak=False)
