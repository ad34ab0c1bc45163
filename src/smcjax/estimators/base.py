"""The estimator interface: what fills the state a law needs from what the sensor measures.

An estimator is an :class:`equinox.Module` holding its settings (an order, the gains it
tunes); its state is a pytree the closed loop integrates beside the plant's in continuous
mode and updates at the samples in sampled mode, as it does a law's
(``smcjax.control.AbstractController``). Its parameters are a dict of scalars like the gains,
so that the swarm tunes law and estimator together (``[tuning] bounds =
{"estimator.L" = [1, 1000]}``).

What it estimates is the plant's display state (the scenario's ``x0`` coordinates): the
closed loop maps it into the law's model (``plant.to_state``) and hands it to the law in
place of the true state.
"""

import abc
import math
from types import MappingProxyType
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .._spec.errors import ConfigError
from .._spec.registry import FILLS, EstimatorInfo, Setting
from .._spec.text import quoted


class Wiring(NamedTuple):
    """Where an estimator sits in the loop (static; ``smcjax.build_closed_loop`` makes it from
    the scenario).

    Attributes
    ----------
    measured : tuple of int
        Display-state indices of the measured signals, in the sensor's order.
    signals : tuple of str
        Their names.
    fill : tuple of (int, int)
        Per display state, the source (j, k): measured signal j's k-th derivative
        (``smcjax._spec.schema.estimator_fill``).
    output : int
        The controlled output's index among the measured signals (-1: not measured).
    relative_degree : int
        The controlled output's relative degree r.
    chain : tuple of int
        The measured signals' indices of y, y', ..., y^(r-1) along the plant's derivative
        chain (-1 where one is not measured).
    """

    measured: tuple
    signals: tuple
    fill: tuple
    output: int
    relative_degree: int
    chain: tuple = ()


class AbstractEstimator(eqx.Module):
    """Abstract estimator of the plant's display state from the measured signals.

    A concrete estimator is built as ``Estimator(wiring=..., order=..., **parameters)``
    (``order`` where its registry entry has one; ``parameters`` its ``parameter_names``).

    Class attributes
    ----------------
    name : str
        Scenario name (``[estimator] kind``).
    parameter_names : tuple of str
        Its tunable parameters (``estimator.<name>`` in ``[tuning] bounds``), each a field
        with its default.

    Fields
    ------
    wiring : Wiring
        What it measures and fills (static).
    """

    name: eqx.AbstractClassVar[str]
    parameter_names: eqx.AbstractClassVar[tuple[str, ...]]

    wiring: eqx.AbstractVar[Wiring]

    @property
    @abc.abstractmethod
    def state_names(self) -> tuple[str, ...]:
        """The names of its state's flattened components (the trace's columns)."""

    @abc.abstractmethod
    def init_state(self, y0, x0):
        """The state at t = 0 from the first measurement ``y0`` (one value per measured
        signal) and the scenario's initial display state ``x0`` (the estimators here start
        from the measurement and zero derivatives; the true x0 is for a user's estimator
        that models a known start)."""

    @abc.abstractmethod
    def estimate(self, state, y, parameters):
        """The display state as the law knows it, from the state and the measurement."""

    @abc.abstractmethod
    def rate(self, state, y, u, known, parameters):
        """Continuous mode: the state's rate under the measurement y and the command u;
        ``known`` is the model's y^(r) = F + G u at the estimate (an observer's model
        input)."""

    @abc.abstractmethod
    def sample_update(self, state, y, u, known, parameters, sample_time):
        """Sampled mode: the state at the next sample from this sample's y, u and
        ``known`` (as for :meth:`rate`), held over the sample."""

    def disturbance(self, state, y, parameters):
        """The estimate of the lumped disturbance on y^(r) that a law may cancel
        (``compensate``), from the state and the reading; None (default) for an estimator
        without one."""
        return None


def estimator_entry(obj, where: str, name: str | None = None):
    """The registry entry of a user's estimator class ``obj`` (an
    :class:`AbstractEstimator` subclass); ``name`` is its scenario name (default: its own).

    Its parameters are its ``parameter_names`` with their class defaults, any value >= 0
    allowed. Optional class attributes: ``order_setting``, a ``Setting(default, lo, hi)`` of
    the derivative orders it takes (``[estimator] order``; it then receives ``order``), and
    ``fills`` (``"derivatives"``, the default, or ``"output"``: how its state fills the law's,
    ``smcjax._spec.schema.estimator_fill``)."""
    if not (isinstance(obj, type) and issubclass(obj, AbstractEstimator)):
        raise ConfigError(
            f"{quoted(where)} is {quoted(getattr(obj, '__name__', type(obj).__name__))}, not an "
            "smcjax.estimators.AbstractEstimator subclass"
        )
    parameters = {}
    for parameter in obj.parameter_names:
        default = getattr(obj, parameter, None)
        if not isinstance(default, int | float) or isinstance(default, bool):
            raise ConfigError(
                f"{where}: parameter {parameter} needs a numeric class default "
                f"(``{parameter}: float = 1.0``)"
            )
        parameters[parameter] = Setting(float(default), 0.0, math.inf)
    order = getattr(obj, "order_setting", None)
    if order is not None and not isinstance(order, Setting):
        raise ConfigError(
            f"{where}: order_setting must be an smcjax Setting(default, lo, hi) of the orders "
            f"it takes, got {quoted(order)}"
        )
    fills = getattr(obj, "fills", "derivatives")
    if fills not in FILLS:
        raise ConfigError(f"{where}: fills must be one of {', '.join(FILLS)}, got {quoted(fills)}")
    return EstimatorInfo(
        name=obj.name if name is None else name,
        target=obj,
        parameters=MappingProxyType(parameters),
        order=order,
        fills=fills,
    )


def signal_state_names(wiring: Wiring, order: int) -> tuple[str, ...]:
    """``<signal>_d<k>``, k = 0 .. order, per measured signal: the columns of an estimator
    that keeps a signal and its derivatives per measured signal (Levant's, the high-gain
    observer's)."""
    return tuple(f"{name}_d{k}" for name in wiring.signals for k in range(order + 1))


def signal_initial_state(wiring: Wiring, order: int, y0):
    """(m, order + 1): each measured signal at its first reading, every derivative 0."""
    z = jnp.zeros((len(wiring.measured), order + 1))
    return z.at[:, 0].set(y0)


def filled_estimate(state, wiring: Wiring):
    """The display state from an (m, order + 1) per-signal state, by ``wiring.fill``."""
    return jnp.stack([state[j, k] for j, k in wiring.fill])
