"""Plants: pure-JAX, control-affine models x' = f(x, p) + g(x, p) u + disturbance.

:class:`AbstractPlant` is the stable contract of a plant; :class:`ControlAffine` builds one
from its ``(F, G)`` (docs/extending.md).
"""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .ball_and_beam import BallAndBeam as BallAndBeam
from .base import AbstractNormalFormPlant as AbstractNormalFormPlant
from .base import AbstractPlant as AbstractPlant
from .cart_pole import CartPole as CartPole
from .cart_pole import CartPoleParams as CartPoleParams
from .conical_tank import ConicalTank as ConicalTank
from .conical_tank import ConicalTankParams as ConicalTankParams
from .control_affine import ControlAffine as ControlAffine
from .dc_motor import DCMotor as DCMotor
from .dc_motor_lag import DCMotorLag as DCMotorLag
from .double_integrator import DoubleIntegrator as DoubleIntegrator
from .inverted_pendulum import InvertedPendulum as InvertedPendulum
from .inverted_pendulum import PendulumParams as PendulumParams
from .magnetic_levitation import MagneticLevitation as MagneticLevitation
from .overhead_crane import OverheadCrane as OverheadCrane
from .van_der_pol import VanDerPol as VanDerPol
from .van_der_pol import VanDerPolParams as VanDerPolParams
