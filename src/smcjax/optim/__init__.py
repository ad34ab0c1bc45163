"""Swarm optimisers for offline gain tuning: standard PSO and the thesis's Modified PSO."""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .base import SwarmOptimiser as SwarmOptimiser
from .base import SwarmState as SwarmState
from .base import state_from_dict as state_from_dict
from .base import state_to_dict as state_to_dict
from .bounds import Bounds as Bounds
from .mpso import MPSO as MPSO
from .mpso import mpso_cognitive as mpso_cognitive
from .mpso import mpso_inertia as mpso_inertia
from .mpso import mpso_social as mpso_social
from .pso import PSO as PSO
from .pso import linear_inertia as linear_inertia
