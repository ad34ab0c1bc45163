"""``--io URL`` and ``open_io(url)``: families of bad URLs (unknown schemes, garbage hosts and
ports, for ``modbus://`` and ``opc.tcp://`` alike) get one line and exit 2, never a
traceback; the good ones open their backend.

Found by fuzzing: ``modbus://host:²`` (``'²'.isdigit()`` is true, ``int('²')`` fails) and a
host label over 63 characters (the resolver's IDNA codec raises) gave tracebacks.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import string

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tank_helpers import assert_one_error_line, cli, gains_document

from smcjax import ConfigError
from smcjax._cli.main import main
from smcjax.bridge import (
    IoAddress,
    ModbusProcessIO,
    OpcUaProcessIO,
    ProcessConfig,
    SimIO,
    open_io,
    parse_io_url,
    parse_modbus_url,
    parse_opcua_url,
)

# A host-name label that starts with a letter (an all-digit name reads as an IPv4 address).
LABEL = st.tuples(
    st.sampled_from(string.ascii_letters),
    st.text(string.ascii_letters + string.digits, max_size=19),
).map("".join)
GOOD_HOST = st.one_of(
    st.lists(LABEL, min_size=1, max_size=4).map(".".join),
    st.ip_addresses(v=4).map(str),
    st.ip_addresses(v=6).map(lambda a: f"[{a}]"),
)
GOOD_PORT = st.integers(1, 65535)

# Non-ASCII digits: superscripts, other scripts' digits, fullwidth digits.
ODD_DIGITS = st.text(
    st.characters(categories=["Nd", "No"], exclude_characters="0123456789"), min_size=1, max_size=5
)
BAD_PORT = st.one_of(
    ODD_DIGITS,
    st.integers(65536, 10**30).map(str),
    st.integers(-(10**6), 0).map(str),
    st.just(""),
    st.text(string.ascii_letters + " +-._", min_size=1, max_size=8),
)
LONG_LABEL = st.text(string.ascii_lowercase, min_size=64, max_size=300)
BAD_HOST = st.one_of(
    st.just(""),
    LONG_LABEL,
    st.tuples(LABEL, LONG_LABEL).map(".".join),
    st.lists(
        st.text(string.ascii_lowercase, min_size=60, max_size=63), min_size=5, max_size=8
    ).map(".".join),  # each label fits, the name (> 253 characters) does not
    st.text(st.characters(exclude_characters=".:[]/"), min_size=1, max_size=30).filter(
        lambda h: not all(c in string.ascii_letters + string.digits + "-" for c in h)
    ),
    LABEL.map(lambda h: f"-{h}"),
    st.just("a..b"),
    st.just("1.2.3.999"),
    st.just("[1.2.3.4]"),
    st.just("[::g]"),
)


#: The networked schemes and their parsers: the same rules for both.
PARSERS = {"modbus": parse_modbus_url, "opc.tcp": parse_opcua_url}
SCHEME = st.sampled_from(sorted(PARSERS))


@settings(max_examples=100, deadline=None)
@given(scheme=SCHEME, host=GOOD_HOST, port=GOOD_PORT)
def test_valid_urls_parse(scheme, host, port):
    parsed_host, parsed_port = PARSERS[scheme](f"{scheme}://{host}:{port}")
    assert parsed_port == port
    assert parsed_host.lower() == host.strip("[]").lower() or ":" in parsed_host
    assert parse_io_url(f"{scheme}://{host}:{port}/") == IoAddress(scheme, parsed_host, port)


def _assert_one_line(message: str) -> None:
    assert "\n" not in message and "\r" not in message
    assert len(message) < 400  # the URL is quoted, cut: a 1 MB argument gives a short line


def _url(parts: tuple) -> str:
    scheme, host, port = parts
    return f"{scheme}://{host}:{port}"


@settings(max_examples=150, deadline=None)
@given(
    scheme=SCHEME,
    url=st.one_of(
        st.tuples(SCHEME, GOOD_HOST, BAD_PORT).map(_url),
        st.tuples(SCHEME, BAD_HOST, GOOD_PORT).map(_url),
        st.tuples(SCHEME, BAD_HOST, BAD_PORT).map(_url),
        st.tuples(SCHEME, GOOD_HOST).map(lambda sh: f"{sh[0]}://{sh[1]}"),  # no port
        st.text(max_size=40),
    ),
)
def test_bad_urls_are_one_line_config_errors(scheme, url):
    # Each parser refuses the other scheme's URLs, and whatever is not a URL of its own.
    valid = url.startswith(f"{scheme}://")
    with pytest.raises(ConfigError) as caught:
        PARSERS[scheme](url)
    _assert_one_line(str(caught.value))
    if valid:
        with pytest.raises(ConfigError) as caught:
            parse_io_url(url)
        _assert_one_line(str(caught.value))


@pytest.fixture(scope="module")
def gains_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("io") / "GAINS.json"
    path.write_text(json.dumps(gains_document()))
    return path


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    url=st.one_of(
        st.tuples(SCHEME, GOOD_HOST, BAD_PORT).map(_url),
        st.tuples(SCHEME, BAD_HOST, GOOD_PORT).map(_url),
    )
)
def test_tank_run_refuses_bad_urls_with_exit_2(url, gains_path, tmp_path):
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = main(
            [
                "tank",
                "run",
                "--gains",
                str(gains_path),
                "--io",
                url,
                "--log",
                str(tmp_path / "run.csv"),
            ]
        )
    lines = stderr.getvalue().splitlines()
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith("smcjax: error: --io ")
    _assert_one_line(lines[0])
    assert not (tmp_path / "run.csv").exists()  # refused before the log was opened


@settings(max_examples=15, deadline=None)
@given(host=BAD_HOST)
def test_tank_serve_refuses_bad_hosts_with_exit_2(host):
    # The port is bad too but checked after the host: a host let through fails the test on
    # the port's message instead of serving forever.
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = main(["tank", "serve", f"--host={host}", "--port", "70000"])
    lines = stderr.getvalue().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("smcjax: error: --host")


# --------------------------------------------------------------------------- open_io(url)
UNKNOWN_SCHEME = st.from_regex(r"\A[A-Za-z][A-Za-z0-9+.-]{0,12}\Z").filter(
    lambda scheme: scheme not in ("sim", "modbus", "opc.tcp")
)
NOT_A_URL = st.one_of(
    st.tuples(UNKNOWN_SCHEME, st.sampled_from([":", "://"]), st.text(max_size=30)).map("".join),
    st.text(max_size=40).filter(lambda u: ":" not in u and u != "sim"),
    st.tuples(st.sampled_from(["sim:", "sim://"]), st.text(min_size=1, max_size=20))
    .map("".join)
    .filter(lambda u: u not in ("sim:", "sim://")),  # the simulated rig has no address
)


@settings(max_examples=150, deadline=None)
@given(url=NOT_A_URL)
def test_open_io_refuses_unknown_schemes_in_one_line_with_the_valid_ones(url):
    with pytest.raises(ConfigError) as caught:
        open_io(url)
    message = str(caught.value)
    _assert_one_line(message)
    assert message.startswith("--io ")
    assert "valid: sim" in message


@pytest.mark.parametrize("url", ["sim", "sim:", "sim://"])
def test_the_simulated_rig_s_urls(url):
    assert parse_io_url(url) == IoAddress("sim")
    io_ = open_io(url, clock=lambda: 0.0, rig=ProcessConfig(level0=20.0))
    assert isinstance(io_, SimIO) and io_.process.level == pytest.approx(20.0)
    io_.connect()
    assert io_.read_valve_ma() == 4.0


@pytest.mark.parametrize(
    ("url", "description"),
    [
        ("modbus://127.0.0.1:5020", "modbus://127.0.0.1:5020"),
        ("modbus://localhost:502/", "modbus://localhost:502"),
        ("modbus://[::1]:5020", "modbus://[::1]:5020"),
    ],
)
def test_modbus_urls_open_a_client(url, description):
    io_ = open_io(url, timeout=0.1)
    try:
        assert isinstance(io_, ModbusProcessIO) and io_.description == description
    finally:
        io_.close()


@pytest.mark.parametrize(
    ("url", "description"),
    [
        ("opc.tcp://127.0.0.1:4840", "opc.tcp://127.0.0.1:4840"),
        ("opc.tcp://localhost:4840/", "opc.tcp://localhost:4840"),
        ("opc.tcp://[::1]:48400", "opc.tcp://[::1]:48400"),
    ],
)
def test_opc_tcp_urls_open_a_client(url, description):
    io_ = open_io(url, timeout=0.1)
    try:
        assert isinstance(io_, OpcUaProcessIO) and io_.description == description
    finally:
        io_.close()


@pytest.mark.parametrize("timeout", [0.0, -1.0, math.inf, math.nan])
def test_a_bad_timeout_is_refused_whatever_the_backend(timeout):
    for url in ("sim", "modbus://127.0.0.1:5020", "opc.tcp://127.0.0.1:4840"):
        with pytest.raises(ConfigError, match="--timeout"):
            open_io(url, timeout=timeout)


@settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(url=NOT_A_URL)
def test_tank_run_refuses_unknown_schemes_with_exit_2(url, gains_path, tmp_path):
    done = cli("tank", "run", "--gains", gains_path, f"--io={url}", "--log", tmp_path / "r.csv")
    assert assert_one_error_line(done, "valid: sim").startswith("smcjax: error: --io ")
    assert not (tmp_path / "r.csv").exists()
