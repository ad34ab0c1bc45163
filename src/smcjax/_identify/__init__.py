"""Identification from rig logs: fit a scenario's plant parameters to a logged run
(docs/identify.md).

``log`` reads the run, ``replay`` integrates the plant open loop through the logged input,
``fit`` sets up the least-squares problem and solves it (:func:`identify`), ``covariance``
gives the standard errors and the undetermined parameters, ``quality`` judges the residuals
against the noise, and ``result`` holds what was found and writes the fitted scenario.
"""

from .covariance import AT_BOUND as AT_BOUND
from .covariance import UNDETERMINED as UNDETERMINED
from .covariance import covariance as covariance
from .fit import identify as identify
from .log import ExperimentLog as ExperimentLog
from .log import read_log as read_log
from .quality import FitQuality as FitQuality
from .replay import Schedule as Schedule
from .replay import make_schedule as make_schedule
from .replay import replay as replay
from .result import IdentifyResult as IdentifyResult
from .result import fitted_document as fitted_document
from .result import plot_identification as plot_identification
