"""The documents smcjax reads and writes, validated in one place: scenario TOML and GAINS.json.

JAX-free (NumPy is not needed either): the core, the command line and the NumPy bridge read
documents through this package. Every problem is one :class:`ConfigError` line naming the key
and, where there is a fixed set, the valid choices; quoted input is cut
(:func:`smcjax._spec.text.quoted`). One module a document part: :mod:`.read` (files),
:mod:`.values`, :mod:`.signals`, :mod:`.robust`, :mod:`.constraints`, :mod:`.actuator`,
:mod:`.sensor`, :mod:`.objectives`, :mod:`.scenario`, :mod:`.gains`, :mod:`.pareto`.
"""

from .actuator import ActuatorSpec as ActuatorSpec
from .constraints import CONSTRAINT_METRICS as CONSTRAINT_METRICS
from .constraints import constraint_report as constraint_report
from .constraints import format_constraint_report as format_constraint_report
from .constraints import infeasible_line as infeasible_line
from .constraints import infeasible_note as infeasible_note
from .constraints import parse_constraints as parse_constraints
from .gains import GAINS_SCHEMA as GAINS_SCHEMA
from .gains import check_gains_envelope as check_gains_envelope
from .gains import document_gains as document_gains
from .gains import gains_document as gains_document
from .gains import read_gains_document as read_gains_document
from .gains import scenario_from_gains_document as scenario_from_gains_document
from .objectives import PARETO_OBJECTIVES as PARETO_OBJECTIVES
from .objectives import parse_objective_list as parse_objective_list
from .objectives import parse_objectives as parse_objectives
from .pareto import PARETO_SCHEMA as PARETO_SCHEMA
from .pareto import check_pareto_document as check_pareto_document
from .pareto import pareto_document as pareto_document
from .pareto import parse_weights as parse_weights
from .pareto import pick_index as pick_index
from .pareto import picked_gains_document as picked_gains_document
from .pareto import read_pareto_document as read_pareto_document
from .read import MAX_NESTING as MAX_NESTING
from .read import parse_toml as parse_toml
from .read import read_json as read_json
from .read import read_text as read_text
from .robust import AGGREGATES as AGGREGATES
from .robust import DISTRIBUTION_KINDS as DISTRIBUTION_KINDS
from .robust import GRID_METHODS as GRID_METHODS
from .robust import parse_distribution as parse_distribution
from .robust import parse_robust as parse_robust
from .scenario import DIFFRAX_STEP_SOLVERS as DIFFRAX_STEP_SOLVERS
from .scenario import FUSED_SOLVERS as FUSED_SOLVERS
from .scenario import MAX_STEPS as MAX_STEPS
from .scenario import MODES as MODES
from .scenario import OBJECTIVES as OBJECTIVES
from .scenario import SOLVERS as SOLVERS
from .scenario import SWITCHING_NAMES as SWITCHING_NAMES
from .scenario import WEIGHTED_TERMS as WEIGHTED_TERMS
from .scenario import ControllerSpec as ControllerSpec
from .scenario import PlantSpec as PlantSpec
from .scenario import Scenario as Scenario
from .scenario import SimulationSpec as SimulationSpec
from .scenario import TuningSpec as TuningSpec
from .scenario import check_gain_names as check_gain_names
from .scenario import check_gain_values as check_gain_values
from .scenario import check_time_grid as check_time_grid
from .scenario import load_scenario as load_scenario
from .scenario import scenario_from_dict as scenario_from_dict
from .sensor import EstimatorSpec as EstimatorSpec
from .sensor import SensorSpec as SensorSpec
from .sensor import estimator_fill as estimator_fill
from .signals import DISTURBANCE_FIELDS as DISTURBANCE_FIELDS
from .signals import REFERENCE_FIELDS as REFERENCE_FIELDS
from .signals import SignalSpec as SignalSpec
from .signals import reference_levels as reference_levels
from .values import MAX_MAGNITUDE as MAX_MAGNITUDE
from .values import check_keys as check_keys
from .values import choice as choice
from .values import number as number
from .values import physical as physical
