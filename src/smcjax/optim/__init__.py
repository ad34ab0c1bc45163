"""Swarm optimisers for offline gain tuning: standard PSO, the thesis's Modified PSO and the
multi-objective MOPSO (Pareto fronts)."""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .base import SwarmOptimiser as SwarmOptimiser
from .base import SwarmState as SwarmState
from .base import state_from_dict as state_from_dict
from .base import state_to_dict as state_to_dict
from .bounds import Bounds as Bounds
from .mopso import MOPSO as MOPSO
from .mopso import MOPSOState as MOPSOState
from .mopso import crowding_distance as crowding_distance
from .mopso import dominates as dominates
from .mopso import non_dominated as non_dominated
from .mpso import MPSO as MPSO
from .mpso import mpso_cognitive as mpso_cognitive
from .mpso import mpso_inertia as mpso_inertia
from .mpso import mpso_social as mpso_social
from .pso import PSO as PSO
from .pso import linear_inertia as linear_inertia
