"""The settings of a distributed run, checked before anything starts; the rules that spread a
batch over several processes' devices; the supervisor's filter of the runtime's log.

Nothing here starts a second process: the flags are refused before the supervisor would, the
device rules are exercised on stand-in devices, and ``initialize_distributed`` is refused
because this process's JAX has started (``tests/sharding/test_distributed.py`` runs real
processes).
"""

import contextlib
import io
from typing import NamedTuple

import jax
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
import smcjax._tuning.sharding as smcjax_sharding
from smcjax._cli._distributed import RuntimeLogFilter
from smcjax._cli.main import main
from smcjax._spec.distributed import MAX_PROCESSES, MAX_TIMEOUT_S, check_settings, process_path
from smcjax._tuning.distributed import input_path, lost_peer, output_path, runtime_error

VALID = {
    "--coordinator": "127.0.0.1:1234",
    "--num-processes": "2",
    "--process-id": "1",
    "--heartbeat-timeout": "30",
    "--init-timeout": "300",
}


def run(*flags, command=("tune", "scenario.toml", "--out", "G.json")) -> tuple[int, str]:
    """``smcjax COMMAND FLAGS`` in this process: (exit status, stderr). Only refusals may
    get here (a valid --distributed would start the supervised worker)."""
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        try:
            status = main([*command, *flags])
        except SystemExit as stop:  # argparse's usage errors
            status = stop.code
    return status, stderr.getvalue()


def assert_refused(flags, starts: str) -> None:
    status, stderr = run(*flags)
    assert status == 2
    assert stderr.count("\n") == 1, stderr
    assert stderr.startswith(f"smcjax: error: {starts}"), stderr


# No deadline: the command line's first call imports its commands, seconds on a loaded
# machine.
NO_DEADLINE = settings(deadline=None)


def _not_a_count(text: str) -> bool:
    return not (text.strip().isascii() and text.strip().isdigit())


# --- bad values: one line, exit 2 ---------------------------------------------------------

_ports_out_of_range = st.one_of(st.integers(max_value=0), st.integers(min_value=65536))
_bad_hosts = st.one_of(
    st.just(""),
    st.text(min_size=1, max_size=12).map(lambda t: f"a{t} b"),  # a space
    st.sampled_from(["a/b", "user@host", "host,other", "-host", "host-", "::1", "[::1"]),
)


@NO_DEADLINE
@given(_ports_out_of_range)
def test_a_port_out_of_range_is_refused(port):
    assert_refused(
        ["--distributed", f"--coordinator=127.0.0.1:{port}"],
        "--coordinator",
    )


@NO_DEADLINE
@given(
    st.one_of(
        _bad_hosts.map(lambda host: f"{host}:1234"), st.text().filter(lambda t: ":" not in t)
    )
)
def test_a_coordinator_that_is_not_host_port_is_refused(value):
    assert_refused(
        ["--distributed", f"--coordinator={value}"],
        "--coordinator must be HOST:PORT (a host name or address and a port from 1 to 65535)",
    )


@NO_DEADLINE
@given(st.text(max_size=8).filter(_not_a_count))
def test_a_port_that_is_not_a_number_is_refused(port):
    assert_refused(["--distributed", f"--coordinator=host:{port}"], "--coordinator must be")


@NO_DEADLINE
@given(
    st.one_of(
        st.integers(max_value=0).map(str),
        st.integers(min_value=MAX_PROCESSES + 1).map(str),
        st.text(max_size=8).filter(_not_a_count),
    )
)
def test_a_bad_process_count_is_refused(value):
    assert_refused(
        ["--distributed", f"--num-processes={value}"],
        f"--num-processes must be a whole number from 1 to {MAX_PROCESSES:,}",
    )


@NO_DEADLINE
@given(st.integers(min_value=1, max_value=64), st.integers(min_value=0, max_value=10**6))
def test_a_process_index_outside_the_count_is_refused(count, beyond):
    index = count + beyond
    assert_refused(
        ["--distributed", f"--num-processes={count}", f"--process-id={index}"],
        f"--process-id must be a whole number from 0 to {count - 1} (--num-processes {count})",
    )


@NO_DEADLINE
@given(st.one_of(st.integers(max_value=-1).map(str), st.text(max_size=8).filter(_not_a_count)))
def test_a_bad_process_index_is_refused(value):
    assert_refused(["--distributed", f"--process-id={value}"], "--process-id must be")


@NO_DEADLINE
@given(
    st.sampled_from(["--heartbeat-timeout", "--init-timeout"]),
    st.one_of(
        st.integers(max_value=0).map(str),
        st.integers(min_value=MAX_TIMEOUT_S + 1).map(str),
        st.text(max_size=8).filter(_not_a_count),
    ),
)
def test_a_bad_timeout_is_refused(flag, value):
    assert_refused(
        ["--distributed", f"{flag}={value}"],
        f"{flag} must be a whole number of seconds from 1 to {MAX_TIMEOUT_S:,}",
    )


@NO_DEADLINE
@given(st.sets(st.sampled_from(sorted(VALID)), min_size=1), st.sampled_from(["tune", "refine"]))
def test_the_settings_need_distributed(flags, command):
    """Any of the settings without ``--distributed`` (a mistake: the run would silently stay
    in one process) is refused, naming them."""
    named = [flag for flag in VALID if flag in flags]  # named in the flags' order
    args = [f"{flag}={VALID[flag]}" for flag in named]
    positional = ("scenario.toml",) if command == "tune" else ("GAINS.json",)
    status, stderr = run(*args, command=(command, *positional, "--out", "G.json"))
    assert status == 2 and stderr.count("\n") == 1
    verb = "needs" if len(named) == 1 else "need"
    assert stderr == (
        f"smcjax: error: {', '.join(named)} {verb} --distributed (a run over several processes)\n"
    )


def test_a_nominal_refinement_is_not_distributed():
    status, stderr = run("--distributed", command=("refine", "GAINS.json", "--out", "R.json"))
    assert status == 2
    assert stderr == (
        "smcjax: error: --distributed shards the --robust grid; a nominal refinement has one "
        "rollout per step (drop --distributed, or add --robust)\n"
    )


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("127.0.0.1:1234", "127.0.0.1:1234"),
        (" node-07.cluster:65535 ", "node-07.cluster:65535"),
        ("[::1]:8476", "[::1]:8476"),
        ("localhost:01", "localhost:1"),
    ],
)
def test_good_coordinators(value, expected):
    assert check_settings(coordinator=value).coordinator == expected


def test_settings_left_out_are_left_to_the_cluster():
    settings = check_settings(num_processes="4", process_id=" 3 ")
    assert settings == (None, 4, 3, 30, 300)


# --- the Python function ------------------------------------------------------------------


@NO_DEADLINE
@given(
    st.one_of(
        st.fixed_dictionaries(
            {"num_processes": st.one_of(st.integers(max_value=0), st.booleans(), st.floats())}
        ),
        st.fixed_dictionaries({"process_id": st.integers(max_value=-1)}),
        st.fixed_dictionaries(
            {"coordinator": st.one_of(st.integers(), st.sampled_from([":", "host", "host:0"]))}
        ),
        st.fixed_dictionaries(
            {"heartbeat_timeout": st.one_of(st.integers(max_value=0), st.floats())}
        ),
    )
)
def test_initialize_distributed_refuses_bad_settings_by_their_names(settings):
    (name,) = settings
    with pytest.raises(sj.ConfigError, match=f"^{name} "):
        sj.initialize_distributed(**settings)


def test_initialize_distributed_comes_before_jax_computes():
    jax.devices()  # this process's JAX has started (as in every test process)
    with pytest.raises(sj.ConfigError, match="must be initialised before JAX computes anything"):
        sj.initialize_distributed("127.0.0.1:1234", 2, 0)
    assert not jax.distributed.is_initialized()


def test_paths_in_one_process_are_the_paths_given():
    assert output_path("G.{process}.json") == "G.{process}.json"
    assert input_path("ck.npz") == "ck.npz"
    assert output_path(None) is None
    assert process_path("out/{process}/G.{process}.json", 3) == "out/3/G.3.json"


@pytest.mark.parametrize(
    ("error", "runtime", "lost"),
    [
        (jax.errors.JaxRuntimeError("UNKNOWN: Gloo AllGather failed: Connection reset"), 1, 1),
        (ValueError("UNKNOWN: Gloo all-reduce failed: Connection closed by peer"), 1, 1),
        (jax.errors.JaxRuntimeError("UNAVAILABLE: failed to connect to all addresses"), 1, 1),
        (jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: Out of memory"), 1, 0),
        (sj.ConfigError("UNKNOWN: a bad argument"), 0, 0),
        (ValueError("could not convert string to float"), 0, 0),
        (RuntimeError("Gloo"), 0, 0),
    ],
)
def test_which_errors_end_a_distributed_run(monkeypatch, error, runtime, lost):
    """In a distributed run, the runtime's errors end the run (exit 3), those of a lost
    peer with the lost-contact line; bad input and other errors are not the runtime's."""
    assert not runtime_error(error) and not lost_peer(error)  # in one process: never
    monkeypatch.setattr(jax.distributed, "is_initialized", lambda: True)
    assert (runtime_error(error), lost_peer(error)) == (bool(runtime), bool(lost))


# --- the batch over several processes' devices ---------------------------------------------


class FakeDevice(NamedTuple):
    id: int
    process_index: int


@pytest.fixture
def processes(monkeypatch):
    """``jax`` as seen from a run of 2 processes, one with 3 devices and one with 2."""
    devices = [FakeDevice(0, 0), FakeDevice(1, 0), FakeDevice(2, 0)]
    devices += [FakeDevice(3, 1), FakeDevice(4, 1)]
    monkeypatch.setattr(smcjax_sharding.jax, "process_count", lambda: 2)
    monkeypatch.setattr(smcjax_sharding.jax, "devices", lambda: devices)
    return devices


@pytest.mark.parametrize(("size", "expected"), [(8, 4), (12, 4), (6, 2), (2, 2), (10, 2)])
def test_auto_takes_as_many_devices_of_every_process_as_divide_the_batch(
    processes, size, expected
):
    """The same count from each process (at most the fewest one has), whatever the work."""
    assert smcjax_sharding.spanning_devices(size, "particles") == expected
    assert smcjax_sharding.resolve_devices("auto", size, 1, "particles") == expected


@pytest.mark.parametrize("size", [5, 7, 1])
def test_a_batch_that_does_not_divide_over_the_processes_is_refused(processes, size):
    with pytest.raises(sj.ConfigError) as refused:
        smcjax_sharding.spanning_devices(size, "particles")
    assert str(refused.value) == (
        f"{size} particles do not divide over the 2 processes; use a multiple of 2"
    )


@pytest.mark.parametrize("devices", [3, 6])
def test_an_uneven_device_count_over_the_processes_is_refused(processes, devices):
    with pytest.raises(sj.ConfigError, match=f"^--devices {devices} over 2 processes must"):
        smcjax_sharding.device_mesh(devices)


def test_the_devices_are_grouped_process_by_process(processes):
    groups = smcjax_sharding._devices_by_process()
    assert [[d.id for d in group] for group in groups] == [[0, 1, 2], [3, 4]]


# --- the supervisor's filter --------------------------------------------------------------

NORMAL = [
    b"tuned Kp, Ki with mpso (8 x 6, seed 6)\n",
    b"\r[######----] iter 3/6  best 834.6\r[##########] iter 6/6  best 834.5\n",  # redrawn
    b"Fine tuning of the law\n",  # begins like a runtime line, is not one
    b"[#####-----] iter 3/6 (a log's progress line)\n",
    b"smcjax: warning: gain Kp sits on its upper bound\n",
]
OWN = b"smcjax: error: process 1 of 2 lost contact\n"
GLOO = (
    b"[Gloo] Rank 0 is connected to 1 peer ranks. Expected number of connected peer ranks is : 1\n"
)
# The runtime's log: XLA's (absl) and gRPC's (its clock not set: seconds since 1970).
RUNTIME = [
    b"E1221 15:48:55.771926   23648 coordination_service.cc:1520] Shutdown barrier failed\n",
    b"E0000 00:00:1734800000.123456   12345 init.cc:229] grpc_wait_for_shutdown timed out\n"
    b"Additional GRPC error information from remote target coordination_service:\n",
]
FATAL = (
    b"F1221 15:53:50.465520   27206 client.h:80] Terminating process because the JAX "
    b"distributed service detected fatal errors.\n"
    b"*** Check failure stack trace: ***\n"
    b"    @     0x7fa8df640634  absl::log_internal::LogMessage::SendToLog()\n"
)


@NO_DEADLINE
@given(
    st.lists(
        st.sampled_from([*range(len(NORMAL)), "gloo", "own", "runtime0", "runtime1", "fatal"]),
        max_size=12,
    ),
    st.lists(st.integers(min_value=0, max_value=3000), max_size=8),
)
def test_the_filter_drops_the_runtime_log_wherever_the_reads_split_it(parts, cuts):
    """Gloo's notices go; from the runtime's first line on, only the worker's own lines
    (``smcjax: ...``)."""
    stream, expected, runtime = b"", b"", False
    for part in parts:
        text = {"gloo": GLOO, "own": OWN, "fatal": FATAL}.get(part)
        if text is None:
            text = RUNTIME[int(part[-1])] if str(part).startswith("runtime") else NORMAL[part]
        stream += text
        runtime |= part == "fatal" or str(part).startswith("runtime")
        if text.startswith(b"smcjax: ") or (part != "gloo" and not runtime):
            expected += text
    bounds = sorted({0, len(stream), *(c for c in cuts if c < len(stream))})
    relay = RuntimeLogFilter()
    out = b"".join(relay.feed(stream[a:b]) for a, b in zip(bounds, bounds[1:], strict=False))
    out += relay.close()
    assert out == expected
    assert relay.fatal == ("fatal" in parts)
    assert bool(relay.held) == runtime
    assert relay.reported == ("own" in parts)


def test_the_filter_read_one_byte_at_a_time():
    """Every split at once: the stream fed byte by byte (a fatal line cut after its first
    40 bytes, before its source file's name, once passed as an ordinary line)."""
    stream = b"".join(NORMAL) + GLOO + OWN + FATAL + b"after the abort\n" + OWN
    relay = RuntimeLogFilter()
    out = b"".join(relay.feed(stream[i : i + 1]) for i in range(len(stream))) + relay.close()
    assert out == b"".join(NORMAL) + OWN + OWN
    assert relay.fatal and relay.held.startswith(b"F1221") and relay.reported


def test_the_filter_keeps_everything_when_asked():
    relay = RuntimeLogFilter(keep_all=True)
    assert relay.feed(GLOO + FATAL) == GLOO + FATAL


def test_stdout_loses_only_gloo_notices():
    relay = RuntimeLogFilter.gloo_only()
    text = GLOO + FATAL + b'{"out": "G.json"}\n'
    assert relay.feed(text) + relay.close() == FATAL + b'{"out": "G.json"}\n'
