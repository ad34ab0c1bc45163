"""``smcjax tank``: run tuned gains on the conical-tank loop, or serve the simulated rig.

``smcjax tank run`` runs the PI-SMC law at a fixed rate against the in-process simulated rig
(``--io sim``) or a process reached over Modbus TCP (``--io modbus://HOST:PORT``) or OPC UA
(``--io opc.tcp://HOST:PORT``), logging every step to a CSV and printing a summary (also
written as JSON next to the log). ``smcjax tank serve`` puts the simulated rig behind the
Modbus TCP register map or (``--protocol opcua``) the OPC UA node map of
docs/tank-bridge.md, advancing its own time at ``--speed``.

This module parses the options and prints; what they mean, their checks and defaults are the
bridge's (:class:`~smcjax.bridge.LoopConfig`, :class:`~smcjax.bridge.ProcessConfig`,
:func:`~smcjax.bridge.open_io`, :func:`~smcjax.bridge.open_server`). It imports only the
NumPy bridge (never JAX); pymodbus only for Modbus, asyncua only for OPC UA.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from .._spec.errors import ConfigError
from .._spec.tank import MODEL_LEVEL_FLOOR
from .._spec.text import quoted
from ..bridge import LoopConfig, ProcessConfig
from ..bridge.io.net import DEFAULT_TIMEOUT_S
from ..bridge.io.opcua import DEFAULT_STALE_AFTER_S
from ..bridge.io.url import SERVE_PROTOCOLS
from ..bridge.loop import HIGH_HIGH_PCT, HIGH_PCT, START_MODES
from ..bridge.signals import DEFAULT_RANGEABILITY, SAFE_VALVE_MA
from ._output import MAX_SEED, bounded_int

#: The defaults the options show: the bridge's own.
LOOP_DEFAULTS = LoopConfig()
RIG_DEFAULTS = ProcessConfig()

RUN_EPILOG = """\
examples:
  smcjax tank run --gains GAINS.json --log run.csv
  smcjax tank run --gains GAINS.json --setpoint 25 --duration 300 --speed 20 --leak-at 150 \\
      --log run.csv
  smcjax tank run --gains GAINS.json --fault sensor:2.0@60:70 --speed 50 --log run.csv
  smcjax tank run --gains GAINS.json --io modbus://127.0.0.1:5020 --log run.csv
  smcjax tank run --gains GAINS.json --io opc.tcp://127.0.0.1:4840 --log run.csv
  smcjax tank run --gains GAINS.json --speed 50 --json --log run.csv > summary.json

Times (--duration, --period, --leak-at, --fault, --lost-after) are process seconds: at
--speed X they pass X times faster than the wall clock. Exit codes: 0 completed or stopped
(Ctrl-C, SIGTERM), 2 bad input, 3 the process was lost for longer than --lost-after (no
answer, bad quality codes or stale values all count as lost), never reached, or unreachable
at the end, 4 the loop or the simulated rig could not keep its period.
"""

SERVE_EPILOG = """\
examples:
  smcjax tank serve --gains GAINS.json --port 5020 --speed 10
  smcjax tank serve --gains GAINS.json --protocol opcua --port 4840 --speed 10

The register map and the node map are in docs/tank-bridge.md (Modbus input register 0:
transmitter current in uA, holding register 0: valve command in uA; OPC UA namespace
urn:smcjax:conical-tank, Tank.LevelCurrent and Tank.ValveCommand in mA). --port 0 picks a
free port; the line printed at start-up gives the address. Ctrl-C or SIGTERM stops the
server (exit code 0); a rig that cannot keep up with --speed stops it with exit code 4.
"""


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``tank`` (with ``run`` and ``serve``) to the top-level subparsers."""
    tank = subparsers.add_parser(
        "tank",
        help="run tuned gains on the conical-tank loop (sim, Modbus TCP or OPC UA), or serve "
        "the rig",
        description=(
            "The real-time conical-tank loop of the thesis's chapter 5: a NumPy-only runtime "
            "for gains tuned with `smcjax tune`."
        ),
    )
    commands = tank.add_subparsers(dest="tank_command", metavar="{run,serve}", required=True)

    run = commands.add_parser(
        "run",
        help="run the PI-SMC law at a fixed rate, log every step",
        description=(
            "Run the tuned PI-SMC law against the simulated rig, a Modbus TCP or an OPC UA "
            "process at a fixed period, with NAMUR sensor-fault, high-high and lost-process "
            "handling."
        ),
        epilog=RUN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("--gains", required=True, metavar="GAINS.json", help="file from `tune`")
    run.add_argument("--log", required=True, metavar="run.csv", help="per-step CSV log")
    run.add_argument(
        "--setpoint",
        type=float,
        metavar="CM",
        help="constant level set-point (default: the gains file's reference)",
    )
    run.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="run length in s (default: the scenario's t1; inf: until stopped)",
    )
    run.add_argument(
        "--period", type=float, metavar="S", help="sample period (default: scenario sample_time)"
    )
    run.add_argument(
        "--io",
        default="sim",
        metavar="sim|modbus://HOST:PORT|opc.tcp://HOST:PORT",
        help="the process: the in-process simulator (default; also sim: or sim://), a "
        "Modbus TCP or an OPC UA server (HOST a name, an IPv4 or an [IPv6] address; PORT "
        "1..65535)",
    )
    run.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="run the clock X times faster than real time (simulations only; default 1)",
    )
    run.add_argument(
        "--lost-after",
        type=float,
        default=LOOP_DEFAULTS.lost_after,
        metavar="S",
        help=f"give up (exit 3) when the process has not answered for S s "
        f"({LOOP_DEFAULTS.lost_after:g})",
    )
    run.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"Modbus or OPC UA connect/response timeout in wall seconds ({DEFAULT_TIMEOUT_S:g})",
    )
    run.add_argument(
        "--stale-after",
        type=float,
        default=DEFAULT_STALE_AFTER_S,
        metavar="S",
        help="OPC UA: the values are stale (the process counts as lost) once the server's "
        f"ProcessTime has stood still for S wall seconds ({DEFAULT_STALE_AFTER_S:g})",
    )
    run.add_argument(
        "--start",
        choices=START_MODES,
        default=LOOP_DEFAULTS.start,
        help="how the law's integral starts: auto (default) is bumpless when the valve is "
        "open (taking over a running loop) and starts at 0 from a closed valve, as `smcjax "
        "simulate` does; bumpless always starts from the valve's command; cold always at 0. "
        "After a fault auto and cold resume from the integral held through it",
    )
    # The flag of earlier releases, kept so that existing scripts run: it meant a start at 0.
    run.add_argument(
        "--no-bumpless",
        dest="start",
        action="store_const",
        const="cold",
        help="the same as --start cold (kept for earlier scripts)",
    )
    run.add_argument(
        "--high-high",
        type=float,
        default=HIGH_HIGH_PCT,
        metavar="PCT",
        help=f"close the valve at this level, %% of H ({HIGH_HIGH_PCT:g})",
    )
    run.add_argument(
        "--high",
        type=float,
        default=HIGH_PCT,
        metavar="PCT",
        help=f"release the high-high interlock below this level, %% of H ({HIGH_PCT:g})",
    )
    run.add_argument(
        "--rangeability",
        type=float,
        default=DEFAULT_RANGEABILITY,
        metavar="R",
        help=f"equal-percentage valve rangeability R_v ({DEFAULT_RANGEABILITY:g})",
    )
    run.add_argument(
        "--model-floor",
        type=float,
        default=MODEL_LEVEL_FLOOR,
        metavar="CM",
        help="the law's model uses max(h, CM) in A(h) and sqrt(h), so that it can "
        f"refill an empty tank, as `smcjax simulate` does; 0 is the printed law "
        f"({MODEL_LEVEL_FLOOR:g})",
    )
    run.add_argument(
        "--json",
        action="store_true",
        help="print the summary as one JSON object on stdout (the start line goes to stderr)",
    )
    sim = run.add_argument_group("simulated rig (--io sim only)")
    _add_rig_arguments(sim)
    sim.add_argument(
        "--replay-noise",
        metavar="FILE",
        help="apply the scenario's [sensor] to the measured level with this noise realisation "
        "(`smcjax simulate --export-noise`), its quantisation and delay: the loop then reads "
        "what the simulation read (a parity check; use with --noise 0)",
    )

    serve = commands.add_parser(
        "serve",
        help="serve the simulated rig over Modbus TCP or OPC UA",
        description="Serve the simulated conical-tank rig over Modbus TCP (pymodbus) or OPC "
        "UA (asyncua).",
        epilog=SERVE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    serve.add_argument(
        "--protocol",
        default="modbus",
        metavar="|".join(SERVE_PROTOCOLS),
        help="Modbus TCP (default) or OPC UA",
    )
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    serve.add_argument(
        "--port",
        type=int,
        help="TCP port ("
        + ", ".join(f"{port} for {name}" for name, port in SERVE_PROTOCOLS.items())
        + "; 0: a free one)",
    )
    serve.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="process time runs X times faster than real time (1)",
    )
    serve.add_argument(
        "--gains",
        metavar="GAINS.json",
        help="take the tank's parameters and initial level from this file",
    )
    serve.add_argument(
        "--rangeability",
        type=float,
        default=DEFAULT_RANGEABILITY,
        metavar="R",
        help=f"equal-percentage valve rangeability R_v ({DEFAULT_RANGEABILITY:g})",
    )
    _add_rig_arguments(serve)

    run.set_defaults(func=run_command)
    serve.set_defaults(func=serve_command)
    return tank


def _add_rig_arguments(group: Any) -> None:
    # Defaults are None, so that `tank run --io modbus://...` (or opc.tcp) can refuse any that
    # is given.
    group.add_argument(
        "--level0",
        type=float,
        metavar="CM",
        help=f"initial level (default: the scenario's x0, else {RIG_DEFAULTS.level0:g})",
    )
    group.add_argument(
        "--valve0",
        type=float,
        metavar="MA",
        help=f"valve command at power-up, 4 (closed) to 20 mA ({SAFE_VALVE_MA:g})",
    )
    group.add_argument(
        "--leak-at", type=float, metavar="S", help="open a leak at this process time"
    )
    group.add_argument(
        "--leak",
        type=float,
        metavar="COEF",
        help="leak coefficient, outflow COEF*sqrt(h) cm^3/s (default: the "
        "scenario's leak, else 0.2*discharge)",
    )
    group.add_argument(
        "--noise",
        type=float,
        metavar="MA",
        help=f"transmitter noise, standard deviation in mA ({RIG_DEFAULTS.sensor_noise_ma:g})",
    )
    group.add_argument(
        "--valve-tau",
        type=float,
        metavar="S",
        help=f"valve first-order lag time constant ({RIG_DEFAULTS.valve_tau:g})",
    )
    group.add_argument(
        "--daq-bits",
        type=int,
        metavar="N",
        help=f"DAQ resolution, 0 = ideal ({RIG_DEFAULTS.daq_input.bits})",
    )
    group.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[:VALUE]@T0[:T1]",
        help="inject a fault: sensor:MA (0 to 24), inflow:CM3S or io, e.g. sensor:2@30:40 "
        "(repeatable)",
    )
    group.add_argument(
        "--seed",
        type=bounded_int(0, MAX_SEED),
        help=f"noise seed ({RIG_DEFAULTS.seed})",
    )
    group.add_argument(
        "--rig-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="give the simulated tank another R, discharge or F_in_max than the gains "
        "file's (the law keeps the file's), e.g. discharge=45 (repeatable)",
    )


#: The rig options, by flag and namespace name: `tank run` over a network refuses them.
RIG_OPTIONS = (
    ("--level0", "level0"),
    ("--valve0", "valve0"),
    ("--leak-at", "leak_at"),
    ("--leak", "leak"),
    ("--noise", "noise"),
    ("--valve-tau", "valve_tau"),
    ("--daq-bits", "daq_bits"),
    ("--fault", "fault"),
    ("--seed", "seed"),
    ("--rig-param", "rig_param"),
    ("--replay-noise", "replay_noise"),
)

#: The tank parameters ``--rig-param`` may change, and the range a value must lie in. H is
#: not among them: the level transmitter spans the gains file's H on both sides.
RIG_PARAMS = ("R", "discharge", "F_in_max")
RIG_PARAM_RANGE = (1e-6, 1e6)


def _parse_rig_params(specs: list[str]) -> dict[str, float]:
    values: dict[str, float] = {}
    low, high = RIG_PARAM_RANGE
    for spec in specs:
        name, sep, text = spec.partition("=")
        if not sep or name not in RIG_PARAMS:
            raise ConfigError(
                f"--rig-param {quoted(spec)} is not NAME=VALUE with NAME one of "
                f"{', '.join(RIG_PARAMS)}"
            )
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not low <= value <= high:
            raise ConfigError(
                f"--rig-param {quoted(spec)}: {name} must be a number from {low:g} to {high:g}"
            )
        values[name] = value
    return values


def _rig_config(args: argparse.Namespace, plant: Any, level0: float, dt: float) -> Any:
    """The simulated rig of the rig options (the checks are the bridge's)."""
    from ..bridge import parse_fault, process_config_for

    return process_config_for(
        replace(plant, **_parse_rig_params(args.rig_param)),
        level0=level0 if args.level0 is None else args.level0,
        dt=dt,
        sensor_noise_ma=args.noise,
        daq_bits=args.daq_bits,
        valve_tau=args.valve_tau,
        rangeability=args.rangeability,
        seed=args.seed,
        faults=[parse_fault(spec) for spec in args.fault],
        initial_valve_ma=args.valve0,
        leak=args.leak,
        leak_start=args.leak_at,
    )


def _refuse_rig_options(args: argparse.Namespace) -> None:
    given = [flag for flag, name in RIG_OPTIONS if getattr(args, name) not in (None, [])]
    if given:
        raise ConfigError(
            f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to --io sim "
            "only; give the rig's options to `smcjax tank serve` for a served process"
        )


@contextmanager
def _stop_on_signals(stop: Any):
    """Route SIGINT and SIGTERM to ``stop(reason)``; a second Ctrl-C interrupts hard."""
    previous: dict[int, Any] = {}
    seen: list[int] = []

    def handler(signum: int, frame: Any) -> None:
        seen.append(signum)
        if signum == signal.SIGINT and len(seen) > 1:
            raise KeyboardInterrupt
        stop("interrupted" if signum == signal.SIGINT else "terminated")

    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def _check_log_paths(args: argparse.Namespace) -> Path | None:
    """Check ``--log`` and the summary beside it before anything runs; return the summary's
    path, or None where the log is a stream (``-``, a device, a FIFO): no file is beside it."""
    from .._spec.files import STREAMED_KINDS, output_kind
    from ..bridge import summary_path_for
    from ._output import check_output_file, check_paths

    check_output_file(args.log, "--log")
    streamed = output_kind(args.log) == "stdout" or output_kind(args.log) in STREAMED_KINDS
    summary = None if streamed else summary_path_for(args.log)
    check_output_file(summary, "the run summary")
    check_paths(
        inputs={"--gains file": args.gains, "--replay-noise file": args.replay_noise},
        outputs={"--log": args.log, "the run summary": summary},
    )
    return summary


def _feedback(args: argparse.Namespace, config: Any, loop_config: LoopConfig) -> Any:
    """The output feedback of the gains file's scenario (None: the law reads the level), with
    the replayed realisation of ``--replay-noise``; notes what the loop applies."""
    from .._spec.noise import read_noise
    from ..bridge import feedback_for

    noise = None
    if args.replay_noise is not None:
        if config.sensor is None:
            raise ConfigError(
                f"--replay-noise needs a [sensor] table in {config.source}'s scenario; it has none"
            )
        if loop_config.duration is None:
            raise ConfigError("--replay-noise needs a finite --duration (the file ends)")
        steps = max(1, round(loop_config.duration / loop_config.period))
        noise = read_noise(args.replay_noise).check(
            config.sensor.measure, loop_config.period, steps
        )
    feedback = feedback_for(config, noise=noise, sensor_model=noise is not None)
    if config.sensor is not None and noise is None:
        _note(
            "the scenario's [sensor] (noise, quantisation, delay) models the transmitter for "
            "the simulation; the loop adds none of it: the rig's transmitter is the sensor"
        )
    if feedback is not None and feedback.estimator is not None:
        estimator = feedback.estimator
        settings = ", ".join(f"{k} {v:g}" for k, v in estimator.parameters.items())
        _note(
            f"estimator {estimator.kind} ({settings}"
            f"{', compensate' if feedback.compensate else ''}) reads the level for the law"
        )
    return feedback


def _note(text: str) -> None:
    print(f"smcjax tank: note: {text}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ tank run
def run_command(args: argparse.Namespace) -> int:
    """``smcjax tank run``: the exit code (0, 3 process lost or not reached, 4 too slow)."""
    from .._spec.files import open_log
    from ..bridge import (
        PiSmcLaw,
        RealTimeLoop,
        ScaledClock,
        StepLog,
        load_gains,
        open_io,
        parse_io_url,
        write_summary,
    )
    from ._output import report_stream

    summary_file = _check_log_paths(args)
    # With --json, stdout carries the summary object alone (stderr, with the log on stdout).
    report = sys.stderr if args.json else report_stream(args.log)
    config = load_gains(args.gains)
    plant, simulation = config.plant, config.simulation
    reference = config.run_reference(args.setpoint)
    period = simulation.sample_time if args.period is None else args.period
    loop_config = LoopConfig.for_plant(
        plant,
        high_high_pct=args.high_high,
        high_pct=args.high,
        period=period,
        duration=simulation.t1 if args.duration is None else args.duration,
        lost_after=args.lost_after,
        start=args.start,
        rangeability=args.rangeability,
    )
    clock = ScaledClock(args.speed)
    address = parse_io_url(args.io)
    if address.scheme == "sim":
        rig = _rig_config(args, plant, simulation.x0, simulation.dt)
    else:
        _refuse_rig_options(args)
        rig = None
    for note in config.sampling_notes(period):
        _note(note)
    feedback = _feedback(args, config, loop_config)
    io = open_io(
        address, clock=clock.now, rig=rig, timeout=args.timeout, stale_after=args.stale_after
    )
    law = PiSmcLaw(
        config.gains,
        config.settings,
        config.model,
        output_limits=config.output_limits,
        sample_time=period,
        model_level_floor=args.model_floor,
    )
    extra = () if feedback is None else feedback.log_columns

    # Written line by line: a crash or a kill keeps every step already run.
    with open_log(args.log) as stream:
        loop = RealTimeLoop(
            io,
            law,
            reference,
            plant,
            loop_config,
            log=StepLog(stream, extra),
            clock=clock,
            feedback=feedback,
        )
        duration = loop_config.duration
        shown_duration = "until stopped" if duration is None else f"{duration:g} s"
        print(
            f"smcjax tank run: {config.source} on {io.description}, period {period:g} s, "
            f"{shown_duration}, speed {clock.speed:g}; log {args.log}",
            file=report,
            flush=True,
        )
        with _stop_on_signals(loop.request_stop):
            summary = loop.run()
    summary.log = str(args.log)
    if args.json:
        print(json.dumps(summary.to_dict()), file=report_stream(args.log), flush=True)
    else:
        print(summary.format(), file=report, flush=True)
    if summary_file is None:
        print("  summary not written: the log is not a file", file=report, flush=True)
    else:
        print(f"  summary {write_summary(summary, summary_file)}", file=report, flush=True)
    if summary.exit_code != 0:
        print(f"smcjax: error: {summary.message}", file=sys.stderr, flush=True)
    return summary.exit_code


# ---------------------------------------------------------------------------- tank serve
def serve_command(args: argparse.Namespace) -> int:
    """``smcjax tank serve``: serve the rig until Ctrl-C / SIGTERM (0), or too slow (4)."""
    from ..bridge import (
        EXIT_TOO_SLOW,
        ProcessTooSlowError,
        SimProcess,
        check_host,
        check_protocol,
        load_gains,
        open_server,
    )

    host = check_host(args.host, "--host")
    protocol = check_protocol(args.protocol)
    port = SERVE_PROTOCOLS[protocol] if args.port is None else args.port
    if not 0 <= port < 65536:
        raise ConfigError(f"--port must be 0..65535, got {port}")
    if args.gains is not None:
        config = load_gains(args.gains)
        plant, level0, dt = config.plant, config.simulation.x0, config.simulation.dt
    else:
        plant, level0, dt = RIG_DEFAULTS.plant, RIG_DEFAULTS.level0, RIG_DEFAULTS.dt
    rig = _rig_config(args, plant, level0, dt)
    server = open_server(protocol, SimProcess(rig), host=host, port=port, speed=args.speed)
    speed = server.speed
    scheme = "opc.tcp" if protocol == "opcua" else protocol
    stop = threading.Event()

    def ready(host: str, port: int) -> None:
        shown = f"[{host}]" if ":" in host else host
        print(
            f"smcjax tank serve: conical tank on {scheme}://{shown}:{port} (speed {speed:g}, "
            f"H {plant.H:g} cm, F_in_max {plant.F_in_max:g} cm^3/s); Ctrl-C stops",
            flush=True,
        )

    with _stop_on_signals(lambda reason: stop.set()):
        try:
            server.serve_forever(stop, on_ready=ready)
        except KeyboardInterrupt:
            pass
        except ProcessTooSlowError as exc:
            print(f"smcjax: error: {exc}", file=sys.stderr, flush=True)
            return EXIT_TOO_SLOW
    print("smcjax tank serve: stopped", flush=True)
    return 0
