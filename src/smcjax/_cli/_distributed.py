"""``--distributed``: one command over several processes (docs/scaling.md, "Several hosts").

Every command that shards a batch (``tune``, ``refine``) registers the same option group
(:func:`add_options`) and, first thing when it runs, calls :func:`start`; a later command
does the same and gets the same flags, checks, outputs rule and exit codes.

The supervisor
    ``smcjax CMD ... --distributed`` runs the command in a child process (the worker) and
    relays its output. JAX's runtime ends a process whose peer died in one of two ways: a
    collective raises (the worker turns that into one line and exit status 3), or the
    runtime's own error thread aborts the process with a page of log and a stack trace
    (``SIGABRT``; JAX offers no hook to handle it in the process). The supervisor sees the
    second as a child killed by a signal and prints the one line and exits 3 instead, so
    either way a peer's death ends every other process within the heartbeat timeout with
    one line and exit status 3. It also keeps the runtime's routine log off the terminal
    (``TF_CPP_MIN_LOG_LEVEL=3``, Gloo's connection notices, gRPC's complaints as a failed
    run tears down: :class:`RuntimeLogFilter`; ``SMCJAX_RUNTIME_LOG=1`` shows everything).
    The worker exits at once if the supervisor dies (killed with ``SIGKILL``, say): it reads
    a socket the supervisor holds, which closes with it.
Exit statuses
    0 done, 2 bad input (every process: the processes compare their verdicts on their
    arguments, :meth:`Processes.checked`), 3 a process died or could not be reached, 130
    interrupted.
"""

import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, TypeVar, cast

from .._spec.distributed import (
    DEFAULT_HEARTBEAT_TIMEOUT_S,
    DEFAULT_INIT_TIMEOUT_S,
    DistributedSettings,
    check_settings,
)
from .._spec.errors import ConfigError
from .._spec.text import cut_lines

# The flags and the settings they give, as the errors name them.
CLI_NAMES = {
    "coordinator": "--coordinator",
    "num_processes": "--num-processes",
    "process_id": "--process-id",
    "heartbeat_timeout": "--heartbeat-timeout",
    "init_timeout": "--init-timeout",
}
# The worker finds the supervisor's socket in this variable (a file descriptor number).
WORKER_ENV = "SMCJAX_DISTRIBUTED_WORKER"
RUNTIME_LOG_ENV = "SMCJAX_RUNTIME_LOG"
LOST_STATUS = 3
T = TypeVar("T")
# Signals the supervisor passes on to the worker (which runs in a process group of its own,
# so that a terminal's Ctrl-C reaches it once, through the supervisor).
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def add_options(parser, check: Callable | None = None) -> None:
    """The ``--distributed`` option group of a command; ``check(args)``, optional, refuses
    (ConfigError) what the command cannot run distributed, before any process starts."""
    parser.set_defaults(distributed_check=check)
    group = parser.add_argument_group(
        "several processes",
        "run as one of several processes that share the batch (docs/scaling.md); settings "
        "left out come from the cluster JAX detects (Slurm, Open MPI, ...)",
    )
    group.add_argument(
        "--distributed",
        action="store_true",
        help="join the other processes with jax.distributed; process 0 writes the outputs "
        "(every process writes a path holding {process}, with its index)",
    )
    group.add_argument(
        "--coordinator", metavar="HOST:PORT", help="process 0's host and a free port there"
    )
    group.add_argument("--num-processes", metavar="N", help="how many processes (>= 1)")
    group.add_argument("--process-id", metavar="I", help="this process's index, 0 to N-1")
    group.add_argument(
        "--heartbeat-timeout",
        metavar="S",
        help=f"seconds of silence after which a process counts as dead (default "
        f"{DEFAULT_HEARTBEAT_TIMEOUT_S})",
    )
    group.add_argument(
        "--init-timeout",
        metavar="S",
        help=f"seconds to wait for every process to join (default {DEFAULT_INIT_TIMEOUT_S})",
    )


def settings(args) -> DistributedSettings | None:
    """The checked settings of ``--distributed``; None without it.

    Raises
    ------
    ConfigError
        A bad value, or one of the other flags given without ``--distributed``.
    """
    given = {field: getattr(args, field) for field in CLI_NAMES}
    if not args.distributed:
        named = [CLI_NAMES[field] for field, value in given.items() if value is not None]
        if named:
            raise ConfigError(
                f"{', '.join(named)} {'needs' if len(named) == 1 else 'need'} --distributed "
                "(a run over several processes)"
            )
        return None
    return check_settings(**given, names=CLI_NAMES)


def lost_message(index=None, count=None, detail: str | None = None) -> str:
    """The one line of a run that lost a process."""
    who = "this process" if index is None else f"process {index} of {count}"
    why = f": {cut_lines(detail, 160)}" if detail else ""
    return (
        f"smcjax: error: {who} lost contact with the other processes (one died or cannot "
        f"be reached{why}); the distributed run stopped"
    )


# --- in the worker ------------------------------------------------------------------------

_channel: socket.socket | None = None
_joined: tuple[int, int] | None = None


def is_worker() -> bool:
    return _channel is not None or WORKER_ENV in os.environ


def _connect() -> None:
    """Take the supervisor's socket, and exit at once when it closes (the supervisor died)."""
    global _channel
    fd = os.environ.pop(WORKER_ENV, None)
    if fd is None or _channel is not None:
        return
    _channel = socket.socket(fileno=int(fd))

    def watch(channel):
        try:
            while channel.recv(64):
                pass
        except OSError:
            pass
        os._exit(LOST_STATUS)

    threading.Thread(target=watch, args=(_channel,), daemon=True).start()


def _tell(message: str) -> None:
    if _channel is not None:
        try:
            _channel.sendall(f"{message}\n".encode())
        except OSError:
            pass


def _stop(line: str, status: int):
    """Leave now, without JAX's shutdown barrier: the peers are gone, it cannot complete."""
    print(line, file=sys.stderr, flush=True)
    sys.stdout.flush()
    _tell(f"exit {status}")
    os._exit(status)


def worker(args, run) -> int:
    """``run(args)`` as a worker: the exit status told to the supervisor, a lost process
    ended with one line and exit 3, an interrupt at once (the others see it end)."""
    from .._tuning.distributed import lost_peer, runtime_error

    _connect()
    try:
        status = run(args)
    except Exception as err:
        if not runtime_error(err):
            raise
        index, count = _joined or (None, None)
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        if lost_peer(err):
            _stop(lost_message(index, count, first), LOST_STATUS)
        who = "this process" if index is None else f"process {index} of {count}"
        _stop(
            f"smcjax: error: {who}: JAX's runtime failed ({cut_lines(first, 160)}); the "
            "distributed run stopped",
            LOST_STATUS,
        )
        raise  # not reached
    _tell(f"exit {status}")
    if status == 130:  # main printed the line; the others see this process end
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


@dataclass(frozen=True)
class Processes:
    """What a command asks of the processes it runs in (one, without ``--distributed``)."""

    index: int = 0
    count: int = 1
    distributed: bool = False

    @property
    def main(self) -> bool:
        """Whether this process reports and writes (process 0)."""
        return self.index == 0

    def output(self, path):
        """This process's own path for an output (None: it writes nothing)."""
        if not self.distributed or path is None:
            return path
        from .._tuning.distributed import output_path

        return output_path(path)

    def input(self, path):
        """This process's path for an input it reads back (``{process}`` replaced)."""
        if not self.distributed or path is None:
            return path
        from .._tuning.distributed import input_path

        return input_path(path)

    def stream(self, stream):
        """``stream`` on process 0; nowhere on the others."""
        return stream if self.main else open(os.devnull, "w")

    def checked(self, check: Callable[[], T]) -> T:
        """``check()`` (the command's checks of its arguments and inputs), its verdict
        compared across the processes: where any process refused, every process stops with
        exit status 2 (the one that refused says why), instead of the others waiting for it.
        """
        if not self.distributed:
            return check()
        from .._tuning.distributed import refused_processes

        try:
            value = check()
        except ConfigError:
            refused_processes(False)  # the others learn it, and stop too
            raise
        refused = refused_processes(True)
        if refused:
            raise ConfigError(
                f"process {', '.join(map(str, refused))} of {self.count} refused its "
                "arguments (its own error says why); every process stops"
            )
        return value


def start(args) -> Processes:
    """Join the other processes if ``--distributed`` was given (before JAX computes
    anything), telling the supervisor; the processes as the command sees them."""
    global _joined
    chosen = settings(args)
    if chosen is None:
        return Processes()
    from .._tuning.distributed import start as join

    cluster = join(chosen, CLI_NAMES)
    _joined = (cluster.process_index, cluster.process_count)
    _tell(f"joined {cluster.process_index} {cluster.process_count}")
    return Processes(cluster.process_index, cluster.process_count, True)


# --- the supervisor -------------------------------------------------------------------------

# A line of XLA's C++ log (absl): severity, date, time, thread, file:line].
# (gRPC writes ``E0000 00:00:1734800000.123456 ...`` before its clock is set: the seconds
# since 1970 in place of the time of day.)
_RUNTIME_LINE = re.compile(rb"[IWEF]\d{4} \d\d:\d\d:[\d.]+ +\d+ [^\s\]]+:\d+\] ")
# Its beginning (before the source file, whose name may be long), to decide on a line not
# yet finished.
_RUNTIME_HEAD = re.compile(rb"[IWEF]\d{4} \d\d:\d\d:[\d.]+ +\d+ ")
_GLOO_NOTICE = b"[Gloo] "
# Enough of a line to tell whether it is one of the runtime's.
_DECIDE_BYTES = 40


class RuntimeLogFilter:
    """The worker's stderr without JAX's runtime log: Gloo's connection notices are
    dropped, and from the runtime's first log line on (XLA's and gRPC's ``F``, ``E``, ``W``
    or ``I`` lines: with ``TF_CPP_MIN_LOG_LEVEL=3``, a fatal error before the runtime's
    abort, or gRPC's complaints as a failing run tears down) everything is held back
    (:attr:`held`, shown after a run that ends well) but the worker's own lines
    (``smcjax: ...``: its error may come while the runtime aborts). Other text passes at
    once, a progress line redrawn with ``\\r`` included; ``keep_all`` passes everything."""

    def __init__(self, keep_all: bool = False):
        self.keep_all = keep_all
        self.runtime, self.head = _RUNTIME_LINE, _RUNTIME_HEAD
        self.pending = b""  # the start of a line not yet decided
        self.passing = False  # the current line is being passed on as it comes
        self.held = b""
        self.fatal = False  # a fatal line was seen: the runtime is aborting the worker
        self.reported = False  # the worker printed its own error line
        self.tail = b""  # the last bytes seen, for a marker split between two reads
        self.starts = b"FIWE["  # how the lines it may drop or hold begin

    @classmethod
    def gloo_only(cls, keep_all: bool = False) -> "RuntimeLogFilter":
        """For the worker's stdout, where Gloo prints its connection notice: that alone is
        dropped (the runtime logs on stderr)."""
        relay = cls(keep_all)
        relay.runtime = relay.head = re.compile(rb"(?!)")
        relay.starts = b"["
        return relay

    def _runtime(self, start: bytes) -> bool:
        """Whether an unfinished line that begins with ``start`` is the runtime's."""
        return bool(self.head.match(start)) or start.startswith(_GLOO_NOTICE)

    def _line(self, line: bytes) -> bytes:
        if line.startswith(_OWN):  # the worker's own line, even one printed during an abort
            return line
        runtime = self.runtime.match(line)
        if self.held or runtime:
            self.fatal |= bool(runtime) and line[:1] == b"F"
            self.held += line
            return b""
        return b"" if line.startswith(_GLOO_NOTICE) else line

    def feed(self, data: bytes) -> bytes:
        """What of ``data`` to show now."""
        seen = self.tail + data
        self.reported |= any(marker in seen for marker in _REPORTS)
        self.tail = seen[-_DECIDE_BYTES:]
        if self.keep_all:
            return data
        out = []
        self.pending += data
        while self.pending:
            head, newline, rest = self.pending.partition(b"\n")
            if self.passing or newline:
                out.append(head + newline if self.passing else self._line(head + newline))
                self.pending = rest
                self.passing = self.passing and not newline
                if not newline:
                    break
                continue
            # An unfinished line: on at once, unless it may be one of the runtime's (then
            # wait for its end), or the runtime is aborting (then hold everything).
            undecided = len(self.pending) < _DECIDE_BYTES and self.pending[:1] in self.starts
            if self.held or undecided or self._runtime(self.pending):
                break
            out.append(self.pending)
            self.pending, self.passing = b"", True
        return b"".join(out)

    def close(self) -> bytes:
        """The rest, once the worker has closed its stderr."""
        rest, self.pending = self.pending, b""
        return self._line(rest) if rest and not self.passing else rest


_REPORTS = (b"smcjax: error:", b"smcjax: interrupted")
_OWN = b"smcjax: "


def _write(data: bytes, stream) -> None:
    """``data`` on ``stream``: as bytes where it has a buffer (a figure written to ``-``)."""
    if not data:
        return
    buffer = getattr(stream, "buffer", None)
    if buffer is not None:
        stream.flush()
        buffer.write(data)
        buffer.flush()
    else:
        stream.write(data.decode(errors="replace"))
        stream.flush()


def supervise(argv: list, chosen: DistributedSettings) -> int:
    """Run ``smcjax ARGV`` as the worker and relay its output; its exit status, or 3 with
    one line where JAX's runtime aborted it or it was killed."""
    keep_all = os.environ.get(RUNTIME_LOG_ENV, "") not in ("", "0")
    ours, theirs = socket.socketpair()
    env = {**os.environ, WORKER_ENV: str(theirs.fileno())}
    if not keep_all:
        env.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    child = subprocess.Popen(
        [sys.executable, "-m", "smcjax", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        pass_fds=(theirs.fileno(),),
        env=env,
        process_group=0,
    )
    theirs.close()
    forwarded: list[int] = []

    def forward(signum, _frame):
        forwarded.append(signum)
        try:
            child.send_signal(signum)
        except ProcessLookupError:
            pass

    previous = {signum: signal.signal(signum, forward) for signum in FORWARDED}
    told: dict = {}
    errors = RuntimeLogFilter(keep_all)
    stdout, stderr = cast(IO[bytes], child.stdout), cast(IO[bytes], child.stderr)
    streams = {
        stdout.fileno(): (RuntimeLogFilter.gloo_only(keep_all), sys.stdout),
        stderr.fileno(): (errors, sys.stderr),
        ours.fileno(): None,
    }
    selector = selectors.DefaultSelector()
    for fd in streams:
        selector.register(fd, selectors.EVENT_READ)
    said = b""
    try:
        while streams:
            for key, _ in selector.select():
                fd = key.fd
                data = ours.recv(256) if fd == ours.fileno() else os.read(fd, 65536)
                if not data:
                    selector.unregister(fd)
                    relay = streams.pop(fd)
                    if relay is not None:
                        _write(relay[0].close(), relay[1])
                    continue
                if streams[fd] is None:  # what the worker tells: "joined I N", "exit C"
                    said += data
                    while b"\n" in said:
                        message, _, said = said.partition(b"\n")
                        key_, _, value = message.decode(errors="replace").partition(" ")
                        told[key_] = value.split()
                    continue
                relay, stream = streams[fd]
                _write(relay.feed(data), stream)
        status = child.wait()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        selector.close()
        ours.close()
    if status == 0 and errors.held:  # a run that ended well: its log was not noise
        _write(errors.held, sys.stderr)
    joined = [int(value) for value in told.get("joined", ())] or [None, None]
    if status == LOST_STATUS and not errors.reported:  # (the worker says why, but in case)
        print(lost_message(*joined), file=sys.stderr)
    if status >= 0:
        return status
    signum = -status
    if signum in forwarded:
        return 128 + signum
    if "exit" in told:  # it had finished, and said how, when the runtime aborted it
        return int(told["exit"][0])
    if errors.reported:
        return LOST_STATUS
    if signum != signal.SIGABRT or not errors.fatal:  # killed, not ended by JAX's runtime
        who = "" if "joined" not in told else " of process {} of {}".format(*joined)
        print(
            f"smcjax: error: the worker{who} was killed ({signal.Signals(signum).name})",
            file=sys.stderr,
        )
        return LOST_STATUS
    if "joined" not in told:
        print(
            f"smcjax: error: could not join the other processes within the --init-timeout "
            f"({chosen.init_timeout} s): is process 0 running and reachable"
            + (f" at {chosen.coordinator}" if chosen.coordinator else "")
            + "?",
            file=sys.stderr,
        )
        return LOST_STATUS
    print(lost_message(*joined), file=sys.stderr)
    return LOST_STATUS


def dispatch(args, argv: list, run) -> int:
    """``run(args)`` for a command with the option group: in this process without
    ``--distributed``; under :func:`supervise` with it; as the worker in the child."""
    try:
        chosen = settings(args)
        if chosen is not None and args.distributed_check is not None:
            args.distributed_check(args)
    except ConfigError as err:
        print(f"smcjax: error: {err}", file=sys.stderr)
        return 2
    if chosen is None:
        return run(args)
    if not is_worker():
        return supervise(argv, chosen)
    return worker(args, run)
