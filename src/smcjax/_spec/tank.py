"""The conical tank's JAX-free facts, one definition for the schema, the JAX plant and the
NumPy bridge: the level it can hold, the controller's model of it, the scenario checks of its
registry entry, and the law's model floor.

The model floor. The tank's inverse (5.9), u = A(h) y'* + discharge sqrt(h), is zero at an empty
tank whatever the demanded rate y'* is (A(0) = 0 and sqrt(0) = 0): read literally, the law can
never refill a tank that has emptied, and a conical tank empties in well under a second from
10 cm with the valve closed. Both implementations of the law therefore evaluate the model terms
A(h) and sqrt(h) at max(h, floor) instead of h. Above the floor the law is the printed one, bit
for bit; below it the law asks for at least the inflow that would hold the floor's level and
fills the tank. A floor of 0 is the printed law exactly.

``smcjax.plants.conical_tank`` (jax.numpy) and ``smcjax.bridge`` (Python floats) both import this
module, so it must never import JAX or NumPy: :func:`model_level` takes the ``maximum`` of the
caller's array library.
"""

import math
from collections.abc import Callable
from typing import Any

from .errors import ConfigError

#: The default floor [cm]: 1 cm, 1.4 % of the default tank's 70 cm. The level settles there
#: only for a set-point at or below it; from 10 cm the thesis's runs never come near it.
MODEL_LEVEL_FLOOR = 1.0


def model_level(
    level: Any, floor: Any = MODEL_LEVEL_FLOOR, *, maximum: Callable[[Any, Any], Any] = max
) -> Any:
    """The level at which the law's model terms A(h) and sqrt(h) are evaluated: max(h, floor).

    Parameters
    ----------
    level : float or array
        The measured (or model) level h [cm].
    floor : float or array, optional
        The floor [cm], default :data:`MODEL_LEVEL_FLOOR`; 0 is the printed law (5.9).
    maximum : callable, optional
        The element-wise maximum of the caller's array library: the builtin ``max`` for
        Python floats (the default; it keeps a NaN level as NaN), ``numpy.maximum`` or
        ``jax.numpy.maximum`` for arrays.

    Returns
    -------
    float or array
        max(level, floor), of the type ``maximum`` returns.
    """
    return maximum(level, floor)


def holdable_level(params, *, leak: bool) -> float:
    """min(H, (F_in_max / outflow coefficient)^2), the outflow coefficient being ``discharge``
    plus, with ``leak``, the leak's: the level at which the full inflow equals the outflow."""
    coefficient = params.discharge + (params.leak if leak else 0.0)
    return float(min(params.H, (params.F_in_max / coefficient) ** 2))


def tank_model_params(params):
    """The tank controller's model of ``params``: the leak is a disturbance it never knows."""
    return params._replace(leak=0.0)


def check_setpoint(level, params, *, leak: bool, what: str = "tank set-point") -> float:
    """A tank set-point must be finite, in [0, H], and at most what the largest inflow can hold,
    the leak's outflow counted when ``leak`` (it opens during the run); returns it as a float.
    One rule for a scenario's reference and the bridge's ``--setpoint``."""
    value = float(level)
    limit = holdable_level(params, leak=leak)
    reachable = f"reachable: 0 to {limit:.4g} cm"
    if not math.isfinite(value):
        raise ConfigError(f"{what} {level} cm is not a finite number; {reachable}")
    if value < 0.0:
        raise ConfigError(f"{what} {value:g} cm is below 0 cm, an empty tank; {reachable}")
    if value > params.H:
        raise ConfigError(
            f"{what} {value:g} cm is above the tank's height H = {params.H:g} cm; {reachable}"
        )
    if value > limit:
        if leak and params.leak > 0:
            raise ConfigError(
                f"{what} {value:g} cm cannot be held once the leak opens: the largest inflow "
                f"F_in_max = {params.F_in_max:.4g} cm^3/s against the outflow (discharge + leak) "
                f"sqrt(h) = ({params.discharge:.4g} + {params.leak:.4g}) sqrt(h) holds at most "
                f"{limit:.4g} cm (F_in_max/(discharge + leak))^2"
            )
        raise ConfigError(
            f"{what} {value:g} cm cannot be held: the largest inflow F_in_max = "
            f"{params.F_in_max:.4g} cm^3/s holds at most {limit:.4g} cm (F_in_max/discharge)^2"
        )
    return value


def check_initial_level(params, x0) -> None:
    """The registry entry's state check: the initial level lies in [0, H]."""
    if not 0.0 <= x0[0] <= params.H:
        raise ConfigError(
            f"simulation.x0: the tank's initial level {x0[0]} cm must be in [0, {params.H}] cm"
        )


def check_reference_levels(params, levels, t1: float) -> None:
    """The registry entry's reference check: every set-point can be held, the leak's outflow
    counted when the leak opens before the run ends."""
    leak = params.leak > 0 and params.leak_start < t1
    for level in levels:
        check_setpoint(level, params, leak=leak)
