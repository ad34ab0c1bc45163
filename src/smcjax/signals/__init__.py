"""Reference signals y_d(t) with analytic derivatives, and disturbances d(t)."""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .base import AbstractDisturbance as AbstractDisturbance
from .base import AbstractReference as AbstractReference
from .disturbances import ConstantDisturbance as ConstantDisturbance
from .disturbances import NoDisturbance as NoDisturbance
from .disturbances import PulseDisturbance as PulseDisturbance
from .disturbances import SineDisturbance as SineDisturbance
from .disturbances import SumDisturbance as SumDisturbance
from .references import ConstantReference as ConstantReference
from .references import SineReference as SineReference
from .references import StepReference as StepReference
