"""The conical-tank law's model floor: one definition for the JAX core and the NumPy bridge.

The tank's inverse (5.9), u = A(h) y'* + discharge sqrt(h), is zero at an empty tank whatever
the demanded rate y'* is (A(0) = 0 and sqrt(0) = 0): read literally, the law can never refill
a tank that has emptied, and a conical tank empties in well under a second from 10 cm with
the valve closed. Both implementations of the law therefore evaluate the model terms A(h) and
sqrt(h) at max(h, floor) instead of h. Above the floor the law is the printed one, bit for
bit; below it the law asks for at least the inflow that would hold the floor's level and
fills the tank. A floor of 0 is the printed law exactly.

This module is imported by ``smcjax.plants.conical_tank`` (jax.numpy) and by
``smcjax.bridge`` (Python floats), so it must never import JAX or NumPy: the function takes
the ``maximum`` of the caller's array library.
"""

from collections.abc import Callable
from typing import Any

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
