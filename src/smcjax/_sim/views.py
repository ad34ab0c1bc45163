"""The closed loop as plain functions of its state, for the tools that drive it from outside
a rollout: python-control's systems (:mod:`smcjax.interop`) and the phase portrait
(:func:`smcjax.plot.phase_portrait`)."""

from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.errors import ConfigError
from .._spec.schema import Scenario
from ..signals import ConstantReference
from .build import build_closed_loop
from .closed_loop import ClosedLoop


class LoopFunctions(NamedTuple):
    """The closed loop as plain functions of its state z (:func:`loop_functions`).

    Attributes
    ----------
    system : ClosedLoop
    controller_states : tuple of str
        The names of z's components after the plant's.
    initial : callable
        ``(x) -> z``: the plant at ``x`` (integrated state), the controller's states at rest.
    rate : callable
        ``(t, z, params, y_d=None) -> z'``.
    outputs : callable
        ``(t, z, params, y_d=None) -> (y, u, s)``: the output, the applied (limited) input and
        the sliding variable.

    ``y_d`` None follows the scenario's reference; a value holds the reference at it (its
    derivatives 0: a set-point, as a rig's operator gives it).
    """

    system: ClosedLoop
    controller_states: tuple
    initial: Callable
    rate: Callable
    outputs: Callable


def loop_functions(scenario: Scenario) -> LoopFunctions:
    """The closed loop of ``scenario`` (its gains) as functions of z.

    The one place outside the rollout that reads the closed loop's state layout (the plant's
    state, then the loop's own: :class:`~smcjax.ClosedLoop`'s ``layout``); it uses only
    ``initial_state``, ``vector_field`` and ``control``. A loop with a sensor is refused: its
    noise is drawn per step of a rollout, which python-control's solvers do not have.
    """
    system, _, _, _ = build_closed_loop(scenario)
    if system.sensor is not None:
        raise ConfigError(
            "the python-control view needs the exact-state loop; remove [sensor] and "
            "[estimator] (their draws are per rollout step)"
        )
    gains = scenario.controller.gains
    n = system.layout.plant_size
    actuator = () if system.actuator is None else ("u_actuator",)

    def at(y_d):
        if y_d is None:
            return system
        return eqx.tree_at(lambda s: s.reference, system, ConstantReference(y_d))

    def initial(x, params=None):
        # A law that starts from what it sees at t = 0 (integral SMC) needs the parameters.
        traced = {name: jnp.asarray(value, dtype=float) for name, value in gains.items()}
        return system.initial_state(jnp.asarray(x, dtype=float), params, None, traced)

    def rate(t, z, params, y_d=None):
        return at(y_d).vector_field(t, z, gains, params)

    def outputs(t, z, params, y_d=None):
        control = at(y_d).control(t, z, gains, params)
        return system.plant.output(z[:n], params), control.u, control.s

    names = (*system.controller.state_names, *actuator)
    return LoopFunctions(system, names, initial, rate, outputs)
