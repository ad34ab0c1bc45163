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
from ._errors import ConfigError as ConfigError
from ._version import __version__ as __version__

_xla_flags.set_xla_flags()

_LAZY = {
    "ClosedLoop": "._closed_loop",
    "SimulationConfig": "._simulate",
    "Solution": "._simulate",
    "rollout": "._simulate",
    "simulate": "._simulate",
    "METRIC_NAMES": "._metrics",
    "objective_value": "._cost",
    "make_cost": "._cost",
    "swarm_cost": "._cost",
    "Scenario": "._scenario",
    "load_scenario": "._scenario",
    "scenario_from_dict": "._scenario",
    "tune": "._tune",
    "TuneResult": "._tune",
    "refine": "._refine",
    "identify": "._identify",
    "IdentifyResult": "._identify",
    "read_log": "._identify",
    "RefineResult": "._refine",
    "robust_cost": "._robust",
    "robust_report": "._robust",
    "register_plant": "._registry",
    "register_controller": "._registry",
    "plants": ".plants",
    "control": ".control",
    "sliding": ".sliding",
    "signals": ".signals",
    "optim": ".optim",
}

if TYPE_CHECKING:
    from . import control as control
    from . import optim as optim
    from . import plants as plants
    from . import signals as signals
    from . import sliding as sliding
    from ._closed_loop import ClosedLoop as ClosedLoop
    from ._cost import make_cost as make_cost
    from ._cost import objective_value as objective_value
    from ._cost import swarm_cost as swarm_cost
    from ._identify import IdentifyResult as IdentifyResult
    from ._identify import identify as identify
    from ._identify import read_log as read_log
    from ._metrics import METRIC_NAMES as METRIC_NAMES
    from ._refine import RefineResult as RefineResult
    from ._refine import refine as refine
    from ._registry import register_controller as register_controller
    from ._registry import register_plant as register_plant
    from ._robust import robust_cost as robust_cost
    from ._robust import robust_report as robust_report
    from ._scenario import Scenario as Scenario
    from ._scenario import load_scenario as load_scenario
    from ._scenario import scenario_from_dict as scenario_from_dict
    from ._simulate import SimulationConfig as SimulationConfig
    from ._simulate import Solution as Solution
    from ._simulate import rollout as rollout
    from ._simulate import simulate as simulate
    from ._tune import TuneResult as TuneResult
    from ._tune import tune as tune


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
