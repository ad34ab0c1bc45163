"""The closed loop: plant + controller + reference + disturbance (+ actuator, estimator), as
one pytree.

The closed-loop state is the plant's state, the controller's state, the actuator's state and
the estimator's state, each a pytree declared by its owner and flattened here into one
vector ``z`` in that order (:class:`StateLayout`): the rollout steps ``z`` component by
component (``smcjax._sim.solvers``), whatever the parts hold. A law without state, a loop
without an actuator or an estimator, adds no component: the PID-type laws' loop is
``z = (x, I)`` as before, a terminal law's ``z = x``.
"""

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from ..control.base import AbstractController, error_signals
from ..estimators.base import AbstractEstimator
from ..plants.base import AbstractPlant
from ..signals.base import AbstractDisturbance, AbstractReference
from .actuator import Actuator
from .metrics import StepRecord
from .sensor import Sensor


class _Part(eqx.Module):
    """One owner's state: its pytree structure and its leaves' shapes (static)."""

    treedef: object = eqx.field(static=True)
    shapes: tuple = eqx.field(static=True)

    @property
    def size(self) -> int:
        return sum(math.prod(shape) for shape in self.shapes)

    def flatten(self, tree):
        leaves = jax.tree.leaves(tree)
        return [jnp.reshape(leaf, (-1,)) for leaf in leaves]

    def unflatten(self, flat):
        leaves, start = [], 0
        for shape in self.shapes:
            size = math.prod(shape)
            leaves.append(jnp.reshape(flat[start : start + size], shape))
            start += size
        return jax.tree.unflatten(self.treedef, leaves)


def _part(tree) -> _Part:
    """The part of a state pytree (arrays, or the ``jax.ShapeDtypeStruct`` of each)."""
    leaves, treedef = jax.tree.flatten(tree)
    return _Part(treedef, tuple(tuple(leaf.shape) for leaf in leaves))


class LoopState(NamedTuple):
    """The closed-loop state by owner: the plant's (integrated coordinates), the
    controller's, the actuator's and the estimator's pytrees."""

    plant: jax.Array
    controller: object
    actuator: object
    estimator: object


class StateLayout(eqx.Module):
    """Where each owner's state lies in the flat closed-loop vector ``z``."""

    plant_size: int = eqx.field(static=True)
    controller: _Part
    actuator: _Part
    estimator: _Part

    @property
    def size(self) -> int:
        return self.plant_size + self.controller.size + self.actuator.size + self.estimator.size

    def split(self, z) -> LoopState:
        n, c, a = self.plant_size, self.controller.size, self.actuator.size
        return LoopState(
            plant=z[:n],
            controller=self.controller.unflatten(z[n : n + c]),
            actuator=self.actuator.unflatten(z[n + c : n + c + a]),
            estimator=self.estimator.unflatten(z[n + c + a :]),
        )

    def join(self, plant, controller, actuator, estimator):
        pieces = [plant]
        pieces += self.controller.flatten(controller)
        pieces += self.actuator.flatten(actuator)
        pieces += self.estimator.flatten(estimator)
        return pieces[0] if len(pieces) == 1 else jnp.concatenate(pieces)

    def join_loop(self, controller, actuator, estimator):
        """The loop states' part of ``z`` (everything after the plant's state); (0,) if the
        loop has none."""
        pieces = self.controller.flatten(controller)
        pieces += self.actuator.flatten(actuator)
        pieces += self.estimator.flatten(estimator)
        if not pieces:
            return jnp.zeros((0,))
        return pieces[0] if len(pieces) == 1 else jnp.concatenate(pieces)


class Control(NamedTuple):
    """The control at one point of the closed loop.

    ``u_raw``: the law's unsaturated input; ``u``: the command after the input bounds;
    ``s``, ``e``: the sliding variable and the error; ``rate``: the rates of the loop's own
    states (controller, actuator, estimator), flattened in :class:`StateLayout`'s order,
    the controller's frozen by the anti-windup rule; ``controller_rate``: the controller's
    rate pytree, for the sampled update.
    """

    u_raw: jax.Array
    u: jax.Array
    s: jax.Array
    e: jax.Array
    rate: jax.Array
    controller_rate: object
    reading: object = None
    known: object = None


class ClosedLoop(eqx.Module):
    """A plant under a controller, tracking a reference against a disturbance.

    The closed-loop state ``z`` holds the plant's state and the controller's (its
    ``init_state``: the PID-type laws' integral, the super-twisting law's v), then the
    actuator's and the estimator's where the loop has them (:class:`StateLayout`).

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
    actuator : Actuator, optional
        The actuator between the command and the plant (first-order lag, rate limit,
        deadband; ``smcjax._sim.actuator``). Default: none, the plant receives the command.
    sensor : Sensor, optional
        What the controller reads (``smcjax._sim.sensor``). Default: none, the law reads the
        exact state.
    estimator : AbstractEstimator, optional
        What fills the state the law needs from the sensor's readings
        (``smcjax.estimators``); needs a sensor. Default: none, the law reads the readings
        themselves (then every state must be measured).
    compensate : bool
        Cancel the estimator's disturbance estimate d^ (an extended state observer's): the
        law's input becomes u - d^ / G, so that y^(r) = F + G u + d - d^ (False).

    Notes
    -----
    The record (the trace and the metrics) is the true loop's: e = y_d - y of the true
    output, s of the true state; what the law saw is its own business.
    """

    plant: AbstractPlant
    controller: AbstractController
    reference: AbstractReference
    disturbance: AbstractDisturbance
    u_limit: float = float("inf")
    model: object = None
    actuator: Actuator | None = None
    sensor: Sensor | None = None
    estimator: AbstractEstimator | None = None
    compensate: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if self.compensate and (
            self.estimator is None
            or type(self.estimator).disturbance is AbstractEstimator.disturbance
        ):
            raise ValueError("compensate needs an estimator with a disturbance estimate")
        n = len(self.plant.state_names)
        if self.estimator is not None and self.sensor is None:
            raise ValueError("an estimator needs a sensor: give the loop a Sensor")
        if self.sensor is not None and self.estimator is None:
            if sorted(self.sensor.measured) != list(range(n)):
                raise ValueError(
                    "without an estimator the sensor must measure every state (the law reads "
                    "the readings as its state)"
                )

    @property
    def layout(self) -> StateLayout:
        return StateLayout(
            plant_size=len(self.plant.state_names),
            controller=_part(self.controller.init_state()),
            actuator=_part(() if self.actuator is None else self.actuator.init_state()),
            estimator=_part(self._estimator_init(None, None)),
        )

    def _estimator_init(self, y0, x0_display):
        if self.estimator is None:
            return ()
        if y0 is None:  # the structure only
            m = len(self.sensor.measured)
            n = len(self.plant.state_names)
            return jax.eval_shape(self.estimator.init_state, jnp.zeros((m,)), jnp.zeros((n,)))
        return self.estimator.init_state(y0, x0_display)

    def initial_state(self, x0, params=None, xi=None):
        """``z`` at t = 0 from the plant's initial state (integrated coordinates); with an
        estimator, ``params`` (the true plant's) and the sensor's first draw ``xi`` give
        the first reading it starts from."""
        actuator = () if self.actuator is None else self.actuator.init_state()
        estimator = ()
        if self.estimator is not None:
            display = self.plant.to_display(x0, params)
            estimator = self._estimator_init(self.sensor.read(display, xi), display)
        return self.layout.join(x0, self.controller.init_state(), actuator, estimator)

    def reading(self, z, params, xi):
        """The sensor's reading of the true state in ``z`` under the draw ``xi``."""
        x = z[: self.layout.plant_size]
        return self.sensor.read(self.plant.to_display(x, params), xi)

    def estimator_parameters(self, gains):
        """The estimator's parameters: its fields, or ``estimator.<name>`` of the gains
        where the swarm tunes them."""
        return {
            name: gains.get(f"estimator.{name}", getattr(self.estimator, name))
            for name in self.estimator.parameter_names
        }

    def seen_state(self, parts, params, reading, gains):
        """``(x_seen, model)``: the state the law reads (the exact one without a sensor; the
        readings, or the estimator's estimate from them, in the model's coordinates)."""
        if self.sensor is None:
            return self.observed(parts.plant, params)
        model = self.model_params(params)
        if self.estimator is None:
            order = sorted(range(len(self.sensor.measured)), key=lambda i: self.sensor.measured[i])
            display = jnp.stack([reading[i] for i in order])
        else:
            display = self.estimator.estimate(
                parts.estimator, reading, self.estimator_parameters(gains)
            )
        return self.plant.to_state(display, model), model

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

    def control(self, t, z, gains, params, xi=None, held=None) -> Control:
        """The :class:`Control` at (t, z) using the controller's model.

        With a sensor, ``xi`` is the sensor's draw for this step and ``held`` the reading the
        law uses where the reading is not the current state's (a delayed one; the sample's
        in sampled mode); ``Control.reading`` is the reading used."""
        parts = self.layout.split(z)
        reading = None
        if self.sensor is not None:
            reading = self.reading(z, params, xi) if held is None else held
        x, model = self.seen_state(parts, params, reading, gains)
        u_raw, s = self.controller.control(
            t, x, parts.controller, gains, self.plant, model, self.reference
        )
        if self.compensate:
            d_hat = self.estimator.disturbance(
                parts.estimator, reading, self.estimator_parameters(gains)
            )
            _, G = self.plant.affine_terms(x, model)
            u_raw = u_raw - d_hat / self.plant.regularised_gain(G, model)
        lo, hi = self.input_bounds(params)
        u = jnp.clip(u_raw, lo, hi)
        sig = error_signals(t, x, self.plant, model, self.reference)
        rate = self.controller.state_rate(sig, s, parts.controller, gains)
        # Conditional integration: freeze a state component while integrating it would push
        # u further into saturation (du/d(component) has the sign of windup_direction).
        direction = self.controller.windup_direction(x, self.plant, model)
        rate = jax.tree.map(
            lambda r, d: jnp.where(d * r * (u_raw - u) > 0.0, 0.0, r), rate, direction
        )
        actuator = () if self.actuator is None else self.actuator.rate(u, parts.actuator)
        estimator, known = (), None
        if self.estimator is not None:
            F, G = self.plant.affine_terms(x, model)
            known = F + G * u
            estimator = self.estimator.rate(
                parts.estimator, reading, u, known, self.estimator_parameters(gains)
            )
        flat = self.layout.join_loop(rate, actuator, estimator)
        return Control(u_raw, u, s, sig.e, flat, rate, reading, known)

    def plant_input(self, z, u):
        """What the plant receives for the command u: the actuator's output (u itself
        without an actuator)."""
        if self.actuator is None:
            return u
        return self.actuator.output(u, self.layout.split(z).actuator)

    def plant_rate(self, t, z, u, params):
        x = z[: self.layout.plant_size]
        return self.plant.dynamics(t, x, self.plant_input(z, u), params, self.disturbance(t))

    def vector_field(self, t, z, gains, params, xi=None, held=None):
        """Continuous mode: the control is evaluated inside the right-hand side (with a
        sensor: under the step's draw ``xi``, or the ``held`` delayed reading)."""
        control = self.control(t, z, gains, params, xi, held)
        return self.rate(t, z, control.u, control.rate, params)

    def rate(self, t, z, u, loop_rate, params):
        """z' from the plant's rate under command u and the loop states' rates."""
        plant = self.plant_rate(t, z, u, params)
        return plant if loop_rate.shape[0] == 0 else jnp.concatenate([plant, loop_rate])

    def held_vector_field(self, t, z, u, params):
        """Sampled mode between samples: u held; the controller's (and estimator's) state
        changes only at the samples, the actuator's keeps its continuous dynamics."""
        layout = self.layout
        actuator = () if self.actuator is None else self.actuator.rate(u, layout.split(z).actuator)
        zero_controller = jax.tree.map(jnp.zeros_like, self.controller.init_state())
        zero_estimator = jax.tree.map(
            lambda leaf: jnp.zeros(leaf.shape, leaf.dtype), self._estimator_init(None, None)
        )
        loop_rate = layout.join_loop(zero_controller, actuator, zero_estimator)
        return self.rate(t, z, u, loop_rate, params)

    def sample_update(self, z, control: Control, sample_time, alive, gains=None):
        """``z`` after the samples' update of the controller's state (forward Euler of its
        anti-windup-gated rate, ``AbstractController.sample_update``) and the estimator's
        (``AbstractEstimator.sample_update`` from the sample's reading and command), unless
        the rollout has diverged."""
        layout = self.layout
        euler = type(self.controller).sample_update is AbstractController.sample_update
        if euler and self.estimator is None:
            # Forward Euler added in place: the update XLA compiled for the integral when it
            # was the loop's only own state, the same program (benchmarks/README.md).
            n, c = layout.plant_size, layout.controller.size
            step = layout.join_loop(control.controller_rate, (), ()) * sample_time
            if c == 1:
                return z.at[n].add(jnp.where(alive, step[0], 0.0))
            return z.at[n : n + c].add(jnp.where(alive, step, 0.0))
        parts = layout.split(z)
        new = self.controller.sample_update(parts.controller, control.controller_rate, sample_time)
        new = jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, parts.controller)
        estimator = parts.estimator
        if self.estimator is not None:
            updated = self.estimator.sample_update(
                estimator,
                control.reading,
                control.u,
                control.known,
                self.estimator_parameters(gains),
                sample_time,
            )
            estimator = jax.tree.map(lambda a, b: jnp.where(alive, a, b), updated, estimator)
        return self.layout.join(parts.plant, new, parts.actuator, estimator)

    def surface(self, t, z, gains, params):
        parts = self.layout.split(z)
        x, model = self.observed(parts.plant, params)
        sig = error_signals(t, x, self.plant, model, self.reference)
        return self.controller.surface(sig, parts.controller, gains)

    def record(self, t, z, u, loop_rate, gains, params) -> StepRecord:
        """The grid-point record: y, e, u, s, s' and |G| at (t, z) under command u, the loop
        states changing at ``loop_rate``."""
        x = z[: self.layout.plant_size]
        x_seen, model = self.observed(x, params)
        sig = error_signals(t, x_seen, self.plant, model, self.reference)
        rate = self.rate(t, z, u, loop_rate, params)
        s, ds = jax.jvp(
            lambda tt, zz: self.surface(tt, zz, gains, params),
            (jnp.asarray(t, dtype=float), z),
            (jnp.ones_like(jnp.asarray(t, dtype=float)), rate),
        )
        _, G = self.plant.affine_terms(x_seen, model)
        return StepRecord(
            t=jnp.asarray(t, dtype=float),
            y=self.plant.output(x, params),
            e=sig.e,
            u=u,
            s=s,
            ds=ds,
            abs_g=jnp.abs(G),
        )
