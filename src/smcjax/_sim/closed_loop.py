"""The closed loop: plant + controller + reference + disturbance, as one pytree."""

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from ..control.base import AbstractController, error_signals
from ..plants.base import AbstractPlant
from ..signals.base import AbstractDisturbance, AbstractReference
from .metrics import StepRecord


class ClosedLoop(eqx.Module):
    """A plant under a controller, tracking a reference against a disturbance.

    The closed-loop state is ``z = (x, I)``: the plant's integrated state and the controller's
    integral state, whose rate is ``controller.integrand`` (the error, I = int_0^t e, for the
    PID, PI and PID surfaces; the super-twisting law's v, v' = -k2 sw(s)).

    Parameters
    ----------
    plant, controller, reference, disturbance
        The four parts.
    u_limit : float
        Symmetric actuator limit |u| <= u_limit (``inf`` for none), intersected with the
        plant's own input range (the tank's [0, F_in_max]).
    model : NamedTuple, optional
        The parameters of the controller's internal model, the one mechanism for a model
        that differs from the true plant. By default the model follows the true parameters
        (``plant.model_params(params)``); a scenario with ``[plant] scale`` and the robust
        grid fix it at the nominal values (already passed through ``plant.model_params``),
        so that a scaled or varied plant is a real model mismatch.
    """

    plant: AbstractPlant
    controller: AbstractController
    reference: AbstractReference
    disturbance: AbstractDisturbance
    u_limit: float = float("inf")
    model: object = None

    def model_params(self, params):
        """The parameters the controller's model uses."""
        return self.plant.model_params(params) if self.model is None else self.model

    def observed(self, x, params):
        """``(x_seen, model)``: the state as the controller knows it (measured, then expressed
        in its model), and the model's parameters."""
        model = self.model_params(params)
        if self.model is None:
            # A model of the true plant knows the true state (AbstractPlant.observed_state).
            # Not calling the map keeps the law's level and the plant's one the same
            # expression, which XLA computes once (tests/core/test_hot_path.py).
            return x, model
        return self.plant.observed_state(x, params, model), model

    def input_bounds(self, params):
        lo, hi = self.plant.input_bounds(params)
        return jnp.maximum(lo, -self.u_limit), jnp.minimum(hi, self.u_limit)

    def control(self, t, z, gains, params):
        """``(u_raw, u, s, e, integral_rate)`` at (t, z) using the controller's model."""
        integral = z[-1]
        x, model = self.observed(z[:-1], params)
        u_raw, s = self.controller.control(
            t, x, integral, gains, self.plant, model, self.reference
        )
        lo, hi = self.input_bounds(params)
        u = jnp.clip(u_raw, lo, hi)
        sig = error_signals(t, x, self.plant, model, self.reference)
        rate = self.controller.integrand(sig, s, gains)
        # Conditional integration: freeze the integral state while integrating would push u
        # further into saturation (du/dI has the sign returned by integral_direction).
        direction = self.controller.integral_direction(x, self.plant, model)
        winding = direction * rate * (u_raw - u) > 0.0
        return u_raw, u, s, sig.e, jnp.where(winding, 0.0, rate)

    def plant_rate(self, t, z, u, params):
        x = z[:-1]
        return self.plant.dynamics(t, x, u, params, self.disturbance(t))

    def vector_field(self, t, z, gains, params):
        """Continuous mode: the control is evaluated inside the right-hand side."""
        _, u, _, _, integral_rate = self.control(t, z, gains, params)
        return jnp.concatenate([self.plant_rate(t, z, u, params), integral_rate[None]])

    def held_vector_field(self, t, z, u, params):
        """Sampled mode between samples: u held, I updated only at the samples."""
        return jnp.concatenate([self.plant_rate(t, z, u, params), jnp.zeros((1,))])

    def surface(self, t, z, gains, params):
        integral = z[-1]
        x, model = self.observed(z[:-1], params)
        sig = error_signals(t, x, self.plant, model, self.reference)
        return self.controller.surface(sig, integral, gains)

    def record(self, t, z, u, integral_rate, gains, params) -> StepRecord:
        """The grid-point record: y, e, u, s, s' and |G| at (t, z) under input u."""
        x_seen, model = self.observed(z[:-1], params)
        sig = error_signals(t, x_seen, self.plant, model, self.reference)
        rate = jnp.concatenate([self.plant_rate(t, z, u, params), integral_rate[None]])
        s, ds = jax.jvp(
            lambda tt, zz: self.surface(tt, zz, gains, params),
            (jnp.asarray(t, dtype=float), z),
            (jnp.ones_like(jnp.asarray(t, dtype=float)), rate),
        )
        _, G = self.plant.affine_terms(x_seen, model)
        return StepRecord(
            t=jnp.asarray(t, dtype=float),
            y=self.plant.output(z[:-1], params),
            e=sig.e,
            u=u,
            s=s,
            ds=ds,
            abs_g=jnp.abs(G),
        )
