"""What every bridge to another tool needs: a plant and its parameters from what the caller
gives, checked vectors, and a gains document applied to a scenario (the closed loop as
functions of its state is :mod:`smcjax._sim.views`).

A *source* is a :class:`~smcjax.Scenario` (its plant, with ``[plant]`` options, parameter
overrides and scale factors), an :class:`smcjax.plants.AbstractPlant` instance or subclass
(checked as a scenario's user plant is), or a plant name (a built-in, a registered name or
``"module:attribute"``). Bad input is one :class:`~smcjax.ConfigError` line.
"""

from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec import registry
from .._spec.errors import ConfigError
from .._spec.schema import (
    Scenario,
    check_gain_names,
    check_gain_values,
    check_gains_envelope,
    document_gains,
    physical,
    read_gains_document,
)
from .._spec.text import cut, quoted
from ..plants.base import AbstractPlant, plant_entry

COORDINATES = ("state", "display")


class Source(NamedTuple):
    """A resolved source: the plant, the true plant's parameters, and the scenario (None for
    a plant given alone)."""

    plant: AbstractPlant
    params: NamedTuple
    scenario: Scenario | None


def resolve_source(source, params, where: str) -> Source:
    """The plant and parameters of ``source`` (see the module docstring); ``params``, when
    given, replaces the parameters: a NamedTuple of the plant's parameter type, or a mapping
    of some of its fields to numbers that overrides them."""
    scenario = None
    if isinstance(source, Scenario):
        scenario = source
        plant, defaults = source.plant.plant(), source.plant.parameters()
    elif isinstance(source, str):
        info = registry.plant_info(source)
        plant, defaults = info.build(), info.default_params()
    elif isinstance(source, AbstractPlant) or (
        isinstance(source, type) and issubclass(source, AbstractPlant)
    ):
        info = plant_entry(source, f"{where}: {cut(repr(source))}")
        plant, defaults = info.build(), info.default_params()
    else:
        raise ConfigError(
            f"{where}: the source is {quoted(type(source).__name__)}; expected a Scenario, an "
            "smcjax.plants.AbstractPlant or a plant name"
        )
    return Source(plant, parameters(plant, defaults, params, where), scenario)


def parameters(plant: AbstractPlant, defaults: NamedTuple, params, where: str) -> NamedTuple:
    """``defaults`` with ``params`` applied: None keeps them, a NamedTuple of their type
    replaces them, a mapping overrides the fields it names (each a finite number)."""
    if params is None:
        return defaults
    fields = defaults._fields
    if isinstance(params, type(defaults)):
        values = params._asdict()
    elif isinstance(params, Mapping):
        unknown = sorted(map(str, set(params) - set(fields)))
        if unknown:
            raise ConfigError(
                f"{where}: unknown {plant.name} parameter "
                f"{quoted(', '.join(map(repr, unknown)))[1:-1]}; valid: {', '.join(fields)}"
            )
        values = {**defaults._asdict(), **params}
    else:
        raise ConfigError(
            f"{where}: params must be a mapping of {plant.name} parameters ({', '.join(fields)}) "
            f"or a {type(defaults).__name__}, got {quoted(type(params).__name__)}"
        )
    return defaults._replace(
        **{k: physical(v, f"{where}: parameter {k}") for k, v in values.items()}
    )


def vector(value, size: int, what: str, where: str) -> np.ndarray:
    """``value`` as a finite float64 vector of ``size`` entries (a scalar counts as one)."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {what} must be numbers, got {quoted(value)}") from None
    if array.ndim == 0 and size == 1:
        array = array[None]
    if array.shape != (size,):
        raise ConfigError(f"{where}: {what} has shape {array.shape}; expected ({size},)")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{where}: {what} must be finite, got {array.tolist()}")
    return array


def state_names(plant: AbstractPlant, coordinates: str = "state") -> tuple:
    """The names of the state components in ``coordinates``: the plant's ``state_names`` in
    display coordinates, and in the integrated state too where the two are the same (the
    plant keeps :meth:`~smcjax.plants.AbstractPlant.to_state`'s identity); otherwise the
    integrated state's are python-control's ``x[i]`` (the tank's volume is not its level)."""
    names = tuple(plant.state_names)
    if coordinates == "display" or type(plant).to_state is AbstractPlant.to_state:
        return names
    return tuple(f"x[{i}]" for i in range(len(names)))


def scenario_with_gains(scenario: Scenario, gains, where: str) -> Scenario:
    """``scenario`` with ``gains`` applied: a GAINS document (the dict ``smcjax tune`` or
    ``smcjax refine`` writes), the path of one, or a mapping of every gain name to its value
    (``TuneResult.gains``, ``scenario.controller.gains``); checked as ``smcjax simulate
    --gains`` checks a gains file."""
    info = scenario.controller.info
    if isinstance(gains, str | Path):
        document = read_gains_document(gains)
        values = document_gains(document, info, cut(str(gains)))
    elif isinstance(gains, Mapping) and "schema" in gains:
        document = check_gains_envelope(dict(gains), f"{where}: gains")
        values = document_gains(document, info, f"{where}: gains")
    elif isinstance(gains, Mapping):
        check_gain_names(info, dict(gains), f"{where}: ")
        values = check_gain_values(info, dict(gains), f"{where}: ")
    else:
        raise ConfigError(
            f"{where}: gains must be a GAINS document, its path or a mapping of "
            f"{', '.join(info.gain_names)}, got {quoted(type(gains).__name__)}"
        )
    return scenario.replace(gains=values)
