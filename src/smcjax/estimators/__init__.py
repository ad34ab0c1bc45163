"""Estimators: what a controller that measures only outputs needs.

Levant's arbitrary-order robust exact differentiator (``levant``), the linear high-gain
observer (``high_gain``) and extended state observer (``eso``) on the repeated-pole observer
of ``linear``, each with its continuous rate and its sampled update, and
:func:`differentiate`, the differentiator run over a logged signal. Their NumPy twins, for
the real-time bridge, are in ``smcjax.bridge.estimators``. :class:`Levant`, :class:`HighGain`
and :class:`ESO` are the closed loop's estimators (``[estimator] kind``) built on them, on
the interface of :class:`AbstractEstimator`. Derivations: docs/derivations.md,
"Levant's differentiator" and "Linear observers".
"""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.estimators import LEVANT_LAMBDAS as LEVANT_LAMBDAS
from .._spec.estimators import LEVANT_ORDERS as LEVANT_ORDERS
from .._spec.estimators import levant_gains as levant_gains
from .base import AbstractEstimator as AbstractEstimator
from .base import Wiring as Wiring
from .differentiation import DIFFERENTIATION_METHODS as DIFFERENTIATION_METHODS
from .differentiation import differentiate as differentiate
from .dob import DOB as DOB
from .eso import ESO as ESO
from .eso import EsoParams as EsoParams
from .eso import eso_disturbance as eso_disturbance
from .eso import eso_rate as eso_rate
from .eso import eso_step as eso_step
from .eso import eso_zoh as eso_zoh
from .high_gain import HighGain as HighGain
from .high_gain import HighGainParams as HighGainParams
from .high_gain import high_gain_pole as high_gain_pole
from .high_gain import high_gain_rate as high_gain_rate
from .high_gain import high_gain_step as high_gain_step
from .high_gain import high_gain_zoh as high_gain_zoh
from .levant import Levant as Levant
from .levant import levant_rate as levant_rate
from .levant import levant_step as levant_step
from .levant import signed_power as signed_power
from .linear import Zoh as Zoh
from .linear import observer_rate as observer_rate
from .linear import pole_gains as pole_gains
from .linear import zoh as zoh
from .linear import zoh_step as zoh_step
