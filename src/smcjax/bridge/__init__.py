"""The NumPy bridge: run gains tuned in JAX on a real (or simulated) conical-tank loop.

Nothing here imports JAX: a lab PC needs only NumPy (and pymodbus for ``--io modbus``, which
is imported only when used). The pieces, from file to valve:

* :func:`load_gains` reads and validates a ``GAINS.json`` (schema ``smcjax.gains/1``);
* :class:`PiSmcLaw` is the tank's PI-type sliding-mode law (5.8)-(5.9), sampled, with
  conditional-integration anti-windup and a bumpless start;
* the signal chain (:class:`LevelTransmitter`, :class:`DaqChannel`,
  :class:`EqualPercentageValve`, the I/P converter, :class:`ValveLag`);
* :class:`SimProcess` is the simulated rig, :class:`SimIO` connects it in-process and
  :class:`TankModbusServer` / :class:`ModbusProcessIO` put it behind Modbus TCP;
* :class:`RealTimeLoop` runs the law at a fixed rate with interlocks, a line-by-line log and
  a summary;
* :func:`simulate_sampled` is the ideal sampled closed loop, which reproduces the JAX core's
  ``smcjax simulate --mode sampled``.

See docs/tank-bridge.md for the signal chain, the register map and the faults.
"""

from ._gains import CONTROLLER_NAME as CONTROLLER_NAME
from ._gains import PLANT_NAME as PLANT_NAME
from ._gains import SCHEMA as SCHEMA
from ._gains import GainsFile as GainsFile
from ._gains import PiSmcGains as PiSmcGains
from ._gains import PiSmcSettings as PiSmcSettings
from ._gains import Reference as Reference
from ._gains import SimulationSettings as SimulationSettings
from ._gains import TankParams as TankParams
from ._gains import check_setpoint as check_setpoint
from ._gains import load_gains as load_gains
from ._gains import parse_gains as parse_gains
from ._law import SAFE_INFLOW as SAFE_INFLOW
from ._law import LawStep as LawStep
from ._law import PiSmcLaw as PiSmcLaw
from ._loop import EXIT_OK as EXIT_OK
from ._loop import EXIT_PROCESS_LOST as EXIT_PROCESS_LOST
from ._loop import EXIT_TOO_SLOW as EXIT_TOO_SLOW
from ._loop import LOG_COLUMNS as LOG_COLUMNS
from ._loop import LoopConfig as LoopConfig
from ._loop import RealTimeLoop as RealTimeLoop
from ._loop import RunSummary as RunSummary
from ._loop import ScaledClock as ScaledClock
from ._loop import StepLog as StepLog
from ._loop import VirtualClock as VirtualClock
from ._loop import summary_path_for as summary_path_for
from ._loop import write_summary as write_summary
from ._modbus import REGISTER_MAP as REGISTER_MAP
from ._modbus import ModbusProcessIO as ModbusProcessIO
from ._modbus import TankModbusServer as TankModbusServer
from ._modbus import check_host as check_host
from ._modbus import parse_modbus_url as parse_modbus_url
from ._process import Fault as Fault
from ._process import ProcessConfig as ProcessConfig
from ._process import ProcessIO as ProcessIO
from ._process import ProcessIOError as ProcessIOError
from ._process import ProcessTooSlowError as ProcessTooSlowError
from ._process import SimIO as SimIO
from ._process import SimProcess as SimProcess
from ._process import parse_fault as parse_fault
from ._process import process_config_for as process_config_for
from ._signals import SAFE_VALVE_MA as SAFE_VALVE_MA
from ._signals import DaqChannel as DaqChannel
from ._signals import EqualPercentageValve as EqualPercentageValve
from ._signals import LevelTransmitter as LevelTransmitter
from ._signals import ValveLag as ValveLag
from ._signals import current_to_position as current_to_position
from ._signals import current_to_pressure as current_to_pressure
from ._signals import is_namur_failure as is_namur_failure
from ._signals import position_to_current as position_to_current
from ._signals import pressure_to_position as pressure_to_position
from ._simulate import SampledTrace as SampledTrace
from ._simulate import simulate_sampled as simulate_sampled
from ._tank import level_from_volume as level_from_volume
from ._tank import surface_area as surface_area
from ._tank import volume_from_level as volume_from_level
