"""``smcjax tank``: run tuned gains on the conical-tank loop, or serve the simulated rig.

``smcjax tank run`` runs the PI-SMC law at a fixed rate against the in-process simulated rig
(``--io sim``) or a process reached over Modbus TCP (``--io modbus://HOST:PORT``), logging
every step to a CSV and printing a summary (also written as JSON next to the log).
``smcjax tank serve`` puts the simulated rig behind the Modbus TCP register map of
docs/tank-bridge.md, advancing its own time at ``--speed``.

This module imports only the NumPy bridge (never JAX); pymodbus only for Modbus.
"""

from __future__ import annotations

import argparse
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

RUN_EPILOG = """\
examples:
  smcjax tank run --gains GAINS.json --log run.csv
  smcjax tank run --gains GAINS.json --setpoint 25 --duration 300 --speed 20 --leak-at 150 \\
      --log run.csv
  smcjax tank run --gains GAINS.json --fault sensor:2.0@60:70 --speed 50 --log run.csv
  smcjax tank run --gains GAINS.json --io modbus://127.0.0.1:5020 --log run.csv

Times (--duration, --period, --leak-at, --fault, --lost-after) are process seconds: at
--speed X they pass X times faster than the wall clock. Exit codes: 0 completed or stopped
(Ctrl-C, SIGTERM), 2 bad input, 3 the process was lost for longer than --lost-after, never
reached, or unreachable at the end, 4 the loop or the simulated rig could not keep its period.
"""

SERVE_EPILOG = """\
example:
  smcjax tank serve --gains GAINS.json --port 5020 --speed 10

The register map is in docs/tank-bridge.md (input register 0: transmitter current in uA;
holding register 0: valve command in uA). --port 0 picks a free port; the line printed at
start-up gives the address. Ctrl-C or SIGTERM stops the server (exit code 0); a rig that
cannot keep up with --speed stops it with exit code 4.
"""


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``tank`` (with ``run`` and ``serve``) to the top-level subparsers."""
    tank = subparsers.add_parser(
        "tank",
        help="run tuned gains on the conical-tank loop (sim or Modbus TCP), or serve the rig",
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
            "Run the tuned PI-SMC law against the simulated rig or a Modbus TCP process at a "
            "fixed period, with NAMUR sensor-fault, high-high and lost-process handling."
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
        metavar="sim|modbus://HOST:PORT",
        help="the process: the in-process simulator (default) or a Modbus TCP server "
        "(HOST a name, an IPv4 or an [IPv6] address; PORT 1..65535)",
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
        default=5.0,
        metavar="S",
        help="give up (exit 3) when the process has not answered for S s (5)",
    )
    run.add_argument(
        "--timeout",
        type=float,
        default=0.5,
        metavar="S",
        help="Modbus connect/response timeout in wall seconds (0.5)",
    )
    run.add_argument(
        "--start",
        choices=("auto", "bumpless", "cold"),
        default="auto",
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
        default=95.0,
        metavar="PCT",
        help="close the valve at this level, %% of H (95)",
    )
    run.add_argument(
        "--high",
        type=float,
        default=90.0,
        metavar="PCT",
        help="release the high-high interlock below this level, %% of H (90)",
    )
    run.add_argument(
        "--rangeability",
        type=float,
        default=50.0,
        metavar="R",
        help="equal-percentage valve rangeability R_v (50)",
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
    sim = run.add_argument_group("simulated rig (--io sim only)")
    _add_rig_arguments(sim)

    serve = commands.add_parser(
        "serve",
        help="serve the simulated rig over Modbus TCP",
        description="Serve the simulated conical-tank rig over Modbus TCP (pymodbus).",
        epilog=SERVE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    serve.add_argument("--port", type=int, default=5020, help="TCP port (5020; 0: a free one)")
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
        default=50.0,
        metavar="R",
        help="equal-percentage valve rangeability R_v (50)",
    )
    _add_rig_arguments(serve)

    run.set_defaults(func=run_command)
    serve.set_defaults(func=serve_command)
    return tank


def _add_rig_arguments(group: Any) -> None:
    group.add_argument(
        "--level0",
        type=float,
        metavar="CM",
        help="initial level (default: the scenario's x0, else 10)",
    )
    group.add_argument(
        "--valve0",
        type=float,
        default=4.0,
        metavar="MA",
        help="valve command at power-up, 4 (closed) to 20 mA (4)",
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
        default=0.005,
        metavar="MA",
        help="transmitter noise, standard deviation in mA (0.005)",
    )
    group.add_argument(
        "--valve-tau",
        type=float,
        default=1.0,
        metavar="S",
        help="valve first-order lag time constant (1.0)",
    )
    group.add_argument(
        "--daq-bits",
        type=int,
        default=12,
        metavar="N",
        help="DAQ resolution over 0..20 mA, 0 = ideal (12)",
    )
    group.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[:VALUE]@T0[:T1]",
        help="inject a fault: sensor:MA, inflow:CM3S or io, e.g. sensor:2@30:40 (repeatable)",
    )
    group.add_argument("--seed", type=int, default=0, help="noise seed (0)")
    group.add_argument(
        "--rig-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="give the simulated tank another R, discharge or F_in_max than the gains "
        "file's (the law keeps the file's), e.g. discharge=45 (repeatable)",
    )


# ---------------------------------------------------------------------------------- helpers
def _positive(value: float | None, option: str, *, allow_inf: bool = False) -> float | None:
    if value is None:
        return None
    if math.isnan(value) or value <= 0.0 or (math.isinf(value) and not allow_inf):
        raise ConfigError(
            f"{option} must be a {'' if allow_inf else 'finite '}number > 0, got {value}"
        )
    return value


#: The tank parameters ``--rig-param`` may change, and the range a value must lie in. H is
#: not among them: the level transmitter spans the gains file's H on both sides.
RIG_PARAMS = ("R", "discharge", "F_in_max")
RIG_PARAM_RANGE = (1e-6, 1e6)


def _parse_rig_params(specs: list[str]) -> dict[str, float]:
    values: dict[str, float] = {}
    low, high = RIG_PARAM_RANGE
    for spec in specs:
        name, sep, text = spec.partition("=")
        shown = repr(spec if len(spec) <= 60 else spec[:60] + "...")
        if not sep or name not in RIG_PARAMS:
            raise ConfigError(
                f"--rig-param {shown} is not NAME=VALUE with NAME one of {', '.join(RIG_PARAMS)}"
            )
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not low <= value <= high:
            raise ConfigError(
                f"--rig-param {shown}: {name} must be a number from {low:g} to {high:g}"
            )
        values[name] = value
    return values


def _rig_plant(args: argparse.Namespace, plant: Any) -> Any:
    """The simulated rig's tank: the scenario's, with --rig-param, --leak-at, --leak applied."""
    plant = replace(plant, **_parse_rig_params(args.rig_param))
    if args.leak is not None and (not math.isfinite(args.leak) or args.leak < 0.0):
        raise ConfigError(f"--leak must be a finite number >= 0, got {args.leak}")
    if args.leak_at is not None and (not math.isfinite(args.leak_at) or args.leak_at < 0.0):
        raise ConfigError(f"--leak-at must be a finite time >= 0 s, got {args.leak_at}")
    if args.leak_at is None and args.leak is None:
        return plant
    coefficient = (
        args.leak
        if args.leak is not None
        else (plant.leak if plant.leak > 0.0 else 0.2 * plant.discharge)
    )
    start = args.leak_at if args.leak_at is not None else plant.leak_start
    return replace(plant, leak=coefficient, leak_start=start)


def _rig_config(args: argparse.Namespace, plant: Any, level0: float, dt: float) -> Any:
    from ..bridge import parse_fault, process_config_for

    if not (args.noise >= 0.0 and math.isfinite(args.noise)):
        raise ConfigError(f"--noise must be a finite number >= 0 mA, got {args.noise}")
    if not (args.valve_tau >= 0.0 and math.isfinite(args.valve_tau)):
        raise ConfigError(f"--valve-tau must be a finite number >= 0 s, got {args.valve_tau}")
    if not 0 <= args.daq_bits <= 32:
        raise ConfigError(f"--daq-bits must be 0 (ideal) to 32, got {args.daq_bits}")
    if not (args.rangeability > 1.0 and math.isfinite(args.rangeability)):
        raise ConfigError(f"--rangeability must be a finite number > 1, got {args.rangeability}")
    if not 0.0 <= level0 <= plant.H:
        raise ConfigError(f"--level0 {level0:g} cm is outside the tank, 0 to {plant.H:g} cm")
    if not 0.0 <= args.valve0 <= 24.0:
        raise ConfigError(f"--valve0 must be a current of 0 to 24 mA, got {args.valve0}")
    return process_config_for(
        _rig_plant(args, plant),
        level0=level0,
        dt=dt,
        sensor_noise_ma=args.noise,
        daq_bits=args.daq_bits,
        valve_tau=args.valve_tau,
        rangeability=args.rangeability,
        seed=args.seed,
        faults=[parse_fault(spec) for spec in args.fault],
        initial_valve_ma=args.valve0,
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
        inputs={"--gains file": args.gains},
        outputs={"--log": args.log, "the run summary": summary},
    )
    return summary


# ------------------------------------------------------------------------------ tank run
def run_command(args: argparse.Namespace) -> int:
    """``smcjax tank run``: the exit code (0, 3 process lost or not reached, 4 too slow)."""
    from .._spec.files import open_log
    from ..bridge import (
        LoopConfig,
        PiSmcLaw,
        RealTimeLoop,
        Reference,
        ScaledClock,
        SimIO,
        SimProcess,
        StepLog,
        check_setpoint,
        load_gains,
        write_summary,
    )
    from ._output import report_stream

    summary_file = _check_log_paths(args)
    report = report_stream(args.log)
    config = load_gains(args.gains)
    plant = config.plant
    if args.setpoint is not None:
        reference = Reference.constant(check_setpoint(args.setpoint, plant, what="--setpoint"))
    else:
        reference = config.reference
        for level in reference.levels():
            try:
                check_setpoint(level, plant, what=f"{config.source}: reference level")
            except ConfigError as exc:
                raise ConfigError(f"{exc} (or give --setpoint)") from None
    period = _positive(args.period, "--period") or config.simulation.sample_time
    duration = _positive(args.duration, "--duration", allow_inf=True)
    if duration is None:
        duration = config.simulation.t1
    speed = _positive(args.speed, "--speed")
    lost_after = args.lost_after
    if not (lost_after >= 0.0 and math.isfinite(lost_after)):
        raise ConfigError(f"--lost-after must be a finite number >= 0 s, got {lost_after}")
    _positive(args.timeout, "--timeout")
    if not 0.0 < args.high < args.high_high <= 100.0:
        raise ConfigError(
            f"--high {args.high:g} and --high-high {args.high_high:g} need "
            "0 < high < high-high <= 100 (% of H)"
        )
    if not (args.rangeability > 1.0 and math.isfinite(args.rangeability)):
        raise ConfigError(f"--rangeability must be a finite number > 1, got {args.rangeability}")
    loop_config = LoopConfig(
        period=period,
        duration=None if math.isinf(duration) else duration,
        high_high_cm=args.high_high / 100.0 * plant.H,
        high_cm=args.high / 100.0 * plant.H,
        lost_after=lost_after,
        start=args.start,
        rangeability=args.rangeability,
    )

    clock = ScaledClock(speed)
    if args.io == "sim":
        level0 = config.simulation.x0 if args.level0 is None else args.level0
        rig = _rig_config(args, plant, level0, config.simulation.dt)
        io: Any = SimIO(SimProcess(rig), clock.now)
    else:
        from ..bridge import parse_modbus_url

        host, port = parse_modbus_url(args.io)
        sim_only = [
            option
            for option, value in (
                ("--fault", args.fault),
                ("--leak-at", args.leak_at),
                ("--leak", args.leak),
                ("--level0", args.level0),
                ("--valve0", args.valve0 != 4.0),
                ("--rig-param", args.rig_param),
            )
            if value
        ]
        if sim_only:
            raise ConfigError(
                f"{', '.join(sim_only)} apply to --io sim only; give them to `smcjax tank "
                "serve` for a Modbus process"
            )
        try:
            from ..bridge import ModbusProcessIO

            io = ModbusProcessIO(host, port, timeout=args.timeout)
        except ImportError:
            raise ConfigError("--io modbus needs pymodbus; install smcjax[hardware]") from None

    if not (args.model_floor >= 0.0 and args.model_floor < plant.H):
        raise ConfigError(
            f"--model-floor must be >= 0 and below H = {plant.H:g} cm, got {args.model_floor}"
        )
    law = PiSmcLaw(
        config.gains,
        config.settings,
        config.model,
        output_limits=config.output_limits,
        sample_time=period,
        model_level_floor=args.model_floor,
    )
    notes = []
    if abs(period - config.simulation.sample_time) > 1e-12 * period:
        notes.append(
            f"period {period:g} s differs from the sample time the gains were tuned at "
            f"({config.simulation.sample_time:g} s)"
        )
    if config.simulation.mode != "sampled":
        notes.append(
            f"the gains were tuned in {config.simulation.mode} mode; this loop samples every "
            f'{period:g} s (tune with mode = "sampled" for gains meant for it)'
        )
    for note in notes:
        print(f"smcjax tank: note: {note}", file=sys.stderr, flush=True)

    # Written line by line: a crash or a kill keeps every step already run.
    with open_log(args.log) as stream:
        loop = RealTimeLoop(
            io, law, reference, plant, loop_config, log=StepLog(stream), clock=clock
        )
        shown_duration = "until stopped" if loop_config.duration is None else f"{duration:g} s"
        print(
            f"smcjax tank run: {config.source} on {io.description}, period {period:g} s, "
            f"{shown_duration}, speed {speed:g}; log {args.log}",
            file=report,
            flush=True,
        )
        with _stop_on_signals(loop.request_stop):
            summary = loop.run()
    summary.log = str(args.log)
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
        TankParams,
        check_host,
        load_gains,
    )

    speed = _positive(args.speed, "--speed")
    host = check_host(args.host, "--host")
    if not 0 <= args.port < 65536:
        raise ConfigError(f"--port must be 0..65535, got {args.port}")
    if args.gains is not None:
        config = load_gains(args.gains)
        plant, level0, dt = config.plant, config.simulation.x0, config.simulation.dt
    else:
        plant, level0, dt = TankParams(), 10.0, 0.01
    if args.level0 is not None:
        level0 = args.level0
    rig = _rig_config(args, plant, level0, dt)
    try:
        import pymodbus  # noqa: F401 - fail early with a clear message
    except ImportError:
        raise ConfigError("tank serve needs pymodbus; install smcjax[hardware]") from None
    from ..bridge import TankModbusServer

    server = TankModbusServer(SimProcess(rig), host=host, port=args.port, speed=speed)
    stop = threading.Event()

    def ready(host: str, port: int) -> None:
        print(
            f"smcjax tank serve: conical tank on modbus://{host}:{port} (speed {speed:g}, "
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
