"""Controllers: the PID baseline, the thesis's sliding-mode laws, and those beyond it
(super-twisting, nonsingular and fast terminal, adaptive, fixed- and predefined-time,
integral and discrete-time SMC, and the higher-order sliding modes twisting,
quasi-continuous and arbitrary-order HOSM)."""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec import registry
from .adaptive_smc import AdaptiveSMC as AdaptiveSMC
from .adaptive_super_twisting import AdaptiveSuperTwisting as AdaptiveSuperTwisting
from .base import AbstractController as AbstractController
from .base import AbstractIntegralController as AbstractIntegralController
from .base import ErrorSignals as ErrorSignals
from .base import error_signals as error_signals
from .discrete_smc import DiscreteSMC as DiscreteSMC
from .discretisation import AbstractSignLaw as AbstractSignLaw
from .fast_terminal import FastTerminal as FastTerminal
from .fixed_time import FixedTime as FixedTime
from .hierarchical_smc import HierarchicalSMC as HierarchicalSMC
from .hosm import HOSM as HOSM
from .integral_smc import IntegralSMC as IntegralSMC
from .none import NoControl as NoControl
from .pi_2smc import PI2SMC as PI2SMC
from .pi_2smc_pd import PI2SMCWithPD as PI2SMCWithPD
from .pi_smc import PISMC as PISMC
from .pid import PID as PID
from .pid_smc import PIDSMC as PIDSMC
from .pid_smc_eq import PIDSMCEquivalent as PIDSMCEquivalent
from .predefined_time import PredefinedTime as PredefinedTime
from .quasi_continuous import QuasiContinuous as QuasiContinuous
from .smc import SMC as SMC
from .super_twisting import SuperTwisting as SuperTwisting
from .terminal import Terminal as Terminal
from .twisting import Twisting as Twisting

# Name -> class of the built-in laws, from the registry (one line per law there).
CONTROLLERS = {name: entry.load() for name, entry in registry.CONTROLLERS.items()}
