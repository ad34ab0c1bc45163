"""Sliding-mode building blocks: surfaces, switching functions and reaching laws.

Each is one small pure function of JAX scalars (or arrays, elementwise).
"""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .higher_order import QUASI_CONTINUOUS_BETAS as QUASI_CONTINUOUS_BETAS
from .higher_order import quasi_continuous as quasi_continuous
from .higher_order import quasi_continuous_ratio as quasi_continuous_ratio
from .higher_order import twisting as twisting
from .implicit import implicit_sign as implicit_sign
from .reaching import bi_power as bi_power
from .reaching import constant_rate as constant_rate
from .reaching import exponential as exponential
from .reaching import first_order_pd as first_order_pd
from .reaching import general as general
from .reaching import power_rate as power_rate
from .reaching import power_rate_exponential as power_rate_exponential
from .reaching import predefined_time as predefined_time
from .reaching import predefined_time_height as predefined_time_height
from .reaching import second_order as second_order
from .reaching import super_twisting as super_twisting
from .surfaces import fast_terminal_equivalent as fast_terminal_equivalent
from .surfaces import fast_terminal_surface as fast_terminal_surface
from .surfaces import linear_surface as linear_surface
from .surfaces import nonsingular_terminal_surface as nonsingular_terminal_surface
from .surfaces import pd_surface as pd_surface
from .surfaces import pi_surface as pi_surface
from .surfaces import pid_surface as pid_surface
from .surfaces import terminal_equivalent as terminal_equivalent
from .surfaces import terminal_power as terminal_power
from .surfaces import terminal_slope as terminal_slope
from .switching import SWITCHING_FUNCTIONS as SWITCHING_FUNCTIONS
from .switching import sat as sat
from .switching import sign as sign
from .switching import switching_function as switching_function
from .switching import tanh_switch as tanh_switch
