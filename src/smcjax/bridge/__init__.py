"""The NumPy bridge: run gains tuned in JAX on a real (or simulated) conical-tank loop.

Nothing here imports JAX: a lab PC needs only NumPy (and pymodbus for ``--io modbus://...``,
asyncua for ``--io opc.tcp://...``: the ``hardware`` extra, each imported only when used).
The pieces, from file to valve, one module each:

* ``gains``: :func:`load_gains` reads and validates a ``GAINS.json`` (schema
  ``smcjax.gains/1``) through the JAX-free schema the core uses;
* ``law``: :class:`PiSmcLaw` is the tank's PI-type sliding-mode law (5.8)-(5.9), sampled,
  with conditional-integration anti-windup and a bumpless start;
* ``signals``: the 4-20 mA signal chain (:class:`LevelTransmitter`, :class:`DaqChannel`,
  :class:`EqualPercentageValve`, the I/P converter, :class:`ValveLag`);
* ``tank``: the cone's geometry and its volume balance (5.1)-(5.7);
* ``io``: the process. :class:`ProcessIO` is what the loop needs from one (``io.base``);
  :class:`SimProcess` is the simulated rig and :class:`SimIO` connects it in-process
  (``io.sim``); :class:`TankModbusServer` / :class:`ModbusProcessIO` put it behind Modbus
  TCP (``io.modbus``), :class:`TankOpcUaServer` / :class:`OpcUaProcessIO` behind OPC UA
  (``io.opcua``), both on :class:`ServedRig` (``io.served``); :func:`open_io` picks a
  backend by URL, ``sim``, ``modbus://HOST:PORT`` or ``opc.tcp://HOST:PORT``, and
  :func:`open_server` a served rig by protocol (``io.url``);
* ``loop``: :class:`RealTimeLoop` runs the law at a fixed rate with interlocks and a
  line-by-line log, configured by :class:`LoopConfig`;
* ``summary``: :class:`RunSummary`, what a run did (with its ISE and TV(u),
  :class:`TrackingMetrics`), printed and written next to the log;
* ``feedback``: :class:`OutputFeedback` is what the law reads with the scenario's
  ``[estimator]`` (:class:`LoopEstimator`, on the NumPy twins of ``estimators``) and, with a
  replayed noise realisation, its ``[sensor]`` (:class:`SensorModel`);
* ``simulate``: :func:`simulate_sampled` is the ideal sampled closed loop, which reproduces
  the JAX core's ``smcjax simulate --mode sampled`` (with its sensor and estimator, under the
  core's noise realisation exported by ``smcjax simulate --export-noise``).

See docs/tank-bridge.md for the signal chain, the register map, the node map and the faults.
"""

from .feedback import LoopEstimator as LoopEstimator
from .feedback import OutputFeedback as OutputFeedback
from .feedback import SensorModel as SensorModel
from .feedback import feedback_for as feedback_for
from .gains import BRIDGE_ESTIMATORS as BRIDGE_ESTIMATORS
from .gains import CONTROLLER_NAME as CONTROLLER_NAME
from .gains import PLANT_NAME as PLANT_NAME
from .gains import SCHEMA as SCHEMA
from .gains import GainsFile as GainsFile
from .gains import PiSmcGains as PiSmcGains
from .gains import PiSmcSettings as PiSmcSettings
from .gains import Reference as Reference
from .gains import SimulationSettings as SimulationSettings
from .gains import TankParams as TankParams
from .gains import check_setpoint as check_setpoint
from .gains import load_gains as load_gains
from .gains import parse_gains as parse_gains
from .io.base import ProcessIO as ProcessIO
from .io.base import ProcessIOError as ProcessIOError
from .io.base import ProcessTooSlowError as ProcessTooSlowError
from .io.modbus import REGISTER_MAP as REGISTER_MAP
from .io.modbus import ModbusProcessIO as ModbusProcessIO
from .io.modbus import TankModbusServer as TankModbusServer
from .io.modbus import parse_modbus_url as parse_modbus_url
from .io.net import check_host as check_host
from .io.opcua import NAMESPACE_URI as NAMESPACE_URI
from .io.opcua import NODE_MAP as NODE_MAP
from .io.opcua import OpcUaProcessIO as OpcUaProcessIO
from .io.opcua import TankOpcUaServer as TankOpcUaServer
from .io.opcua import parse_opcua_url as parse_opcua_url
from .io.served import ServedRig as ServedRig
from .io.sim import Fault as Fault
from .io.sim import ProcessConfig as ProcessConfig
from .io.sim import SimIO as SimIO
from .io.sim import SimProcess as SimProcess
from .io.sim import parse_fault as parse_fault
from .io.sim import process_config_for as process_config_for
from .io.sim import with_leak as with_leak
from .io.url import IO_SCHEMES as IO_SCHEMES
from .io.url import SERVE_PROTOCOLS as SERVE_PROTOCOLS
from .io.url import IoAddress as IoAddress
from .io.url import check_protocol as check_protocol
from .io.url import open_io as open_io
from .io.url import open_server as open_server
from .io.url import parse_io_url as parse_io_url
from .law import SAFE_INFLOW as SAFE_INFLOW
from .law import LawStep as LawStep
from .law import PiSmcLaw as PiSmcLaw
from .loop import LOG_COLUMNS as LOG_COLUMNS
from .loop import LoopConfig as LoopConfig
from .loop import RealTimeLoop as RealTimeLoop
from .loop import ScaledClock as ScaledClock
from .loop import StepLog as StepLog
from .loop import VirtualClock as VirtualClock
from .signals import SAFE_VALVE_MA as SAFE_VALVE_MA
from .signals import DaqChannel as DaqChannel
from .signals import EqualPercentageValve as EqualPercentageValve
from .signals import LevelTransmitter as LevelTransmitter
from .signals import ValveLag as ValveLag
from .signals import current_to_position as current_to_position
from .signals import current_to_pressure as current_to_pressure
from .signals import is_namur_failure as is_namur_failure
from .signals import position_to_current as position_to_current
from .signals import pressure_to_position as pressure_to_position
from .simulate import SampledTrace as SampledTrace
from .simulate import simulate_sampled as simulate_sampled
from .summary import EXIT_OK as EXIT_OK
from .summary import EXIT_PROCESS_LOST as EXIT_PROCESS_LOST
from .summary import EXIT_TOO_SLOW as EXIT_TOO_SLOW
from .summary import RunSummary as RunSummary
from .summary import TrackingMetrics as TrackingMetrics
from .summary import summary_path_for as summary_path_for
from .summary import write_summary as write_summary
from .tank import level_from_volume as level_from_volume
from .tank import surface_area as surface_area
from .tank import volume_from_level as volume_from_level
