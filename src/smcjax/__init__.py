"""smcjax: design, simulate and tune sliding-mode controllers with JAX and diffrax.

The public surface is re-exported here. It is loaded lazily (PEP 562) so that the NumPy-only
real-time runtime, ``smcjax.bridge``, can be imported on a lab PC without importing JAX.
Importing any of the names below enables float64 in JAX (the default for simulation
accuracy; see docs/precision.md). ``import smcjax`` itself, before JAX starts, lets XLA:CPU
compile each rollout loop as one function and show one device per core (``_xla_flags``;
docs/scaling.md).
"""

import importlib
from typing import TYPE_CHECKING

from . import _xla_flags
from ._spec.errors import ConfigError as ConfigError
from ._version import __version__ as __version__

_xla_flags.set_xla_flags()

_LAZY = {
    "Actuator": "._sim.actuator",
    "ClosedLoop": "._sim.closed_loop",
    "SimulationConfig": "._sim.simulate",
    "Solution": "._sim.simulate",
    "rollout": "._sim.simulate",
    "simulate": "._sim.simulate",
    "chattering": "._chattering.predict",
    "Chattering": "._chattering.predict",
    "chattering_sweep": "._chattering.sweep",
    "ChatteringSweep": "._chattering.sweep",
    "METRIC_NAMES": "._sim.metrics",
    "objective_value": "._tuning.cost",
    "make_cost": "._tuning.cost",
    "swarm_cost": "._tuning.cost",
    "Scenario": "._spec.schema",
    "load_scenario": "._spec.schema",
    "scenario_from_dict": "._spec.schema",
    "build_closed_loop": "._sim.build",
    "sensor_noise": "._sim.build",
    "tune": "._tuning.tune",
    "TuneResult": "._tuning.tune",
    "tune_pareto": "._tuning.pareto",
    "ParetoResult": "._tuning.pareto",
    "read_pareto_document": "._spec.schema",
    "pick_index": "._spec.schema",
    "picked_gains_document": "._spec.schema",
    "refine": "._tuning.refine",
    "identify": "._identify",
    "IdentifyResult": "._identify",
    "read_log": "._identify",
    "RefineResult": "._tuning.refine",
    "robust_cost": "._tuning.robust",
    "robust_report": "._tuning.robust",
    "validate": "._tuning.validate",
    "Validation": "._tuning.validate",
    "sensitivity": "._tuning.sensitivity",
    "Sensitivity": "._tuning.sensitivity",
    "sobol_indices": "._tuning.sensitivity",
    "SobolIndices": "._tuning.sensitivity",
    "initialize_distributed": "._tuning.distributed",
    "Cluster": "._tuning.distributed",
    "register_plant": "._spec.registry",
    "register_controller": "._spec.registry",
    "register_estimator": "._spec.registry",
    "to_control": ".interop.python_control",
    "linearise": ".interop.python_control",
    "differentiate": ".estimators.differentiation",
    "plants": ".plants",
    "control": ".control",
    "sliding": ".sliding",
    "signals": ".signals",
    "optim": ".optim",
    "estimators": ".estimators",
}

if TYPE_CHECKING:
    from . import control as control
    from . import estimators as estimators
    from . import optim as optim
    from . import plants as plants
    from . import signals as signals
    from . import sliding as sliding
    from ._chattering.predict import Chattering as Chattering
    from ._chattering.predict import chattering as chattering
    from ._chattering.sweep import ChatteringSweep as ChatteringSweep
    from ._chattering.sweep import chattering_sweep as chattering_sweep
    from ._identify import IdentifyResult as IdentifyResult
    from ._identify import identify as identify
    from ._identify import read_log as read_log
    from ._sim.actuator import Actuator as Actuator
    from ._sim.build import build_closed_loop as build_closed_loop
    from ._sim.build import sensor_noise as sensor_noise
    from ._sim.closed_loop import ClosedLoop as ClosedLoop
    from ._sim.metrics import METRIC_NAMES as METRIC_NAMES
    from ._sim.simulate import SimulationConfig as SimulationConfig
    from ._sim.simulate import Solution as Solution
    from ._sim.simulate import rollout as rollout
    from ._sim.simulate import simulate as simulate
    from ._spec.registry import register_controller as register_controller
    from ._spec.registry import register_estimator as register_estimator
    from ._spec.registry import register_plant as register_plant
    from ._spec.schema import Scenario as Scenario
    from ._spec.schema import load_scenario as load_scenario
    from ._spec.schema import pick_index as pick_index
    from ._spec.schema import picked_gains_document as picked_gains_document
    from ._spec.schema import read_pareto_document as read_pareto_document
    from ._spec.schema import scenario_from_dict as scenario_from_dict
    from ._tuning.cost import make_cost as make_cost
    from ._tuning.cost import objective_value as objective_value
    from ._tuning.cost import swarm_cost as swarm_cost
    from ._tuning.distributed import Cluster as Cluster
    from ._tuning.distributed import initialize_distributed as initialize_distributed
    from ._tuning.pareto import ParetoResult as ParetoResult
    from ._tuning.pareto import tune_pareto as tune_pareto
    from ._tuning.refine import RefineResult as RefineResult
    from ._tuning.refine import refine as refine
    from ._tuning.robust import robust_cost as robust_cost
    from ._tuning.robust import robust_report as robust_report
    from ._tuning.sensitivity import Sensitivity as Sensitivity
    from ._tuning.sensitivity import SobolIndices as SobolIndices
    from ._tuning.sensitivity import sensitivity as sensitivity
    from ._tuning.sensitivity import sobol_indices as sobol_indices
    from ._tuning.tune import TuneResult as TuneResult
    from ._tuning.tune import tune as tune
    from ._tuning.validate import Validation as Validation
    from ._tuning.validate import validate as validate
    from .estimators.differentiation import differentiate as differentiate
    from .interop.python_control import linearise as linearise
    from .interop.python_control import to_control as to_control


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'smcjax' has no attribute {name!r}")
    from . import _jax_setup  # noqa: F401  (float64 before any array is made)

    module = importlib.import_module(_LAZY[name], __name__)
    value = module if _LAZY[name] == f".{name}" else getattr(module, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted([*globals(), *_LAZY])
