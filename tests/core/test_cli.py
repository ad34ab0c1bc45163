"""``smcjax simulate`` and ``smcjax check`` end to end, their handling of every kind of bad
input, and the progress line of the long-running commands.

One good run goes through a real ``python -m smcjax`` process (the console entry point).
Everything else calls the same entry point (``smcjax._cli.main.main``, which ``python -m
smcjax`` exits with) in-process, through conftest's ``cli``: each case costs milliseconds
instead of a JAX import, the exit status and stderr are the ones the process would produce,
and an uncaught exception (what would print a traceback) fails the test.
"""

import contextlib
import copy
import csv
import io
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax._cli._progress import ProgressLine
from smcjax._cli.main import main

BASE = {
    "plant": {"name": "van_der_pol"},
    "controller": {
        "name": "pid_smc",
        "gains": {"Kp": 105.0, "Ki": 8.0, "Kd": 0.8, "k": 35.0, "ksc": 1.5},
        "alpha": 0.5,
        "switching": "sat",
        "boundary": 0.05,
        "u_limit": 200.0,
    },
    "reference": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
    "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    "simulation": {"t1": 0.5, "dt": 0.01, "sample_time": 0.02},
    "tuning": {"bounds": {"Kp": [1.0, 300.0]}},
}
TANK = {
    "plant": {"name": "conical_tank"},
    "controller": {"name": "pi_smc", "gains": {"Kp": 105.0, "Ki": 4.2, "k": 35.0, "ksc": 1.5}},
    "reference": {"kind": "constant", "value": 3.0},
    "simulation": {"t1": 1.0, "dt": 0.01},
}
GAINS_SCHEMA = "smcjax.gains/1"


def toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(value)


def run_main(args, capsys):
    """``smcjax ARGS`` in-process: ``(exit status, stdout, stderr)``."""
    try:
        rc = main(args)
    except SystemExit as stop:  # argparse usage errors
        rc = stop.code
    out, err = capsys.readouterr()
    return rc, out, err


def to_toml(data):
    lines = []
    for table, content in data.items():
        lines.append(f"[{table}]")
        lines.extend(f"{key} = {toml_value(value)}" for key, value in content.items())
        lines.append("")
    return "\n".join(lines)


def write_scenario(directory, data, name="scenario.toml"):
    path = directory / name
    path.write_text(data if isinstance(data, str) else to_toml(data))
    return path


def write_gains(directory, payload, name="GAINS.json"):
    path = directory / name
    path.write_text(payload if isinstance(payload, str) else json.dumps(payload))
    return path


def smcjax_process(args, cwd, timeout=300):
    env = {**os.environ, "MPLCONFIGDIR": str(cwd / ".mpl")}
    return subprocess.run(
        [sys.executable, "-m", "smcjax", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def assert_usage_error(rc, stderr, *fragments, prefix="smcjax: error:"):
    """Exit status 2, one stderr line with the prefix, no traceback, the fragments in it."""
    assert rc == 2, stderr
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(prefix), stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, stderr)


def _reject_non_json(token):
    raise AssertionError(f"{token} is not JSON (NaN and infinities must be written as null)")


def read_csv(path):
    with path.open() as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


# --- good runs, and a sample of the bad ones as a user types them --------------------------


def test_help(cli, tmp_path):
    """``smcjax simulate --help`` documents the command's options and exits 0."""
    proc = cli("simulate", "--help", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for option in ("--out", "--gains", "--mode", "--plot", "--json"):
        assert option in proc.stdout


def _edit(base, path, value):
    """A deep copy of ``base`` with the dotted ``path`` set to ``value`` (deleted if None)."""
    data = copy.deepcopy(base)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node.setdefault(key, {})
    if value is None:
        node.pop(last)
    else:
        node[last] = value
    return data


# The runs of this module, each in its own directory beside BASE's scenario.toml, with
# relative paths: name -> (files to write, command line after ``simulate SCENARIO``). "table"
# is the real process; "json" and "gains" reuse its program (the persistent compilation
# cache, tests/conftest.py, then this process's own).
RUNS = {
    "table": ({}, ["--out", "trace.csv"]),
    "sampled": ({}, ["--out", "sampled.csv", "--mode", "sampled"]),
    "json": ({}, ["--out", "trace2.csv", "--json", "--plot", "fig.png"]),
    "base": ({}, ["--out", "base.csv", "--json"]),
    "gains": (
        {
            "GAINS.json": {
                "schema": GAINS_SCHEMA,
                "controller": "pid_smc",
                "gains": {"Kp": 20.0, "Ki": 8.0, "Kd": 0.8, "k": 5.0, "ksc": 1.5},
            }
        },
        ["--out", "tuned.csv", "--gains", "GAINS.json", "--json"],
    ),
    "bad malformed TOML": ({"bad.toml": "[plant\nname = 'van_der_pol'\n"}, ["--out", "x.csv"]),
    "bad zero Kd": ({"bad.toml": _edit(BASE, "controller.gains.Kd", 0.0)}, ["--out", "x.csv"]),
    "bad CLI option": ({}, ["--out", "x.csv", "--frobnicate"]),
    "too many steps": (
        {"bad.toml": _edit(_edit(BASE, "simulation.t1", 1e6), "simulation.dt", 1e-6)},
        ["--out", "x.csv"],
    ),
}


def _folder(root, name):
    """RUNS[name]'s directory with its files; returns (directory, its command line)."""
    files, args = RUNS[name]
    directory = root / name.replace(" ", "_")
    directory.mkdir()
    write_scenario(directory, BASE)
    scenario = "scenario.toml"
    for filename, content in files.items():
        if filename.endswith(".toml"):
            write_scenario(directory, content, filename)
            scenario = filename
        else:
            write_gains(directory, content, filename)
    return directory, ["simulate", scenario, *args]


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    """The module's one real ``python -m smcjax`` process: (directory, CompletedProcess)."""
    directory, args = _folder(tmp_path_factory.mktemp("cli"), "table")
    return directory, smcjax_process(args, directory, timeout=120)


@pytest.fixture
def run(cli, tmp_path):
    """``run(name) -> (directory, CliRun)``: RUNS[name] in-process."""

    def run(name):
        directory, args = _folder(tmp_path, name)
        return directory, cli(*args, cwd=directory)

    return run


def test_run_writes_trace_csv_and_prints_metrics(table):
    """A run writes one CSV row per grid point t = 0, dt, ..., t1 (t1/dt + 1 rows) with
    columns t, the state names, u, e, s, and prints the metric table."""
    directory, proc = table
    assert proc.returncode == 0, proc.stderr
    header, rows = read_csv(directory / "trace.csv")
    assert ",".join(header).startswith("t,x1,x2,u,e,s")
    assert rows.shape[0] == 51
    np.testing.assert_allclose(rows[:, 0], np.arange(51) * 0.01, atol=1e-12)
    assert np.all(np.isfinite(rows))
    for name in ("ise", "settling_time", "chattering", "max_abs_u"):
        assert any(line.split()[0] == name for line in proc.stdout.splitlines() if line.split())


def test_json_output_and_plot(table, run):
    """``--json`` prints exactly one JSON object with the metrics; ``--plot`` writes a PNG;
    the trace is the same as without these options."""
    directory, proc = run("json")
    assert proc.returncode == 0, proc.stderr
    assert len(proc.stdout.strip().splitlines()) == 1
    metrics = json.loads(proc.stdout, parse_constant=_reject_non_json)  # strict JSON
    assert isinstance(metrics, dict)
    keys = (
        "ise",
        "iae",
        "itae",
        "rise_time",
        "settling_time",
        "overshoot",
        "chattering",
        "effort",
        "max_abs_u",
    )
    for key in keys:
        assert key in metrics
    assert metrics["max_abs_u"] <= 200.0 + 1e-9
    assert (directory / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table_dir, _ = table
    assert (directory / "trace2.csv").read_text() == (table_dir / "trace.csv").read_text()


def test_sampled_mode(table, run):
    """``--mode sampled`` runs the zero-order hold: u is constant over each sample period
    (sample_time / dt = 2 rows) and the trace differs from the continuous one."""
    directory, proc = run("sampled")
    assert proc.returncode == 0, proc.stderr
    header, rows = read_csv(directory / "sampled.csv")
    u = rows[:-1, header.index("u")].reshape(-1, 2)
    assert np.all(u[:, 0] == u[:, 1])
    table_dir, _ = table
    _, continuous = read_csv(table_dir / "trace.csv")
    assert not np.allclose(rows, continuous)


def test_gains_file_changes_result(run):
    """``--gains GAINS.json`` (schema smcjax.gains/1) overrides the scenario's gains."""
    _, proc = run("gains")
    assert proc.returncode == 0, proc.stderr
    _, base = run("base")
    assert base.returncode == 0, base.stderr
    tuned, base = json.loads(proc.stdout), json.loads(base.stdout)
    assert tuned["ise"] != pytest.approx(base["ise"], rel=1e-6)


@pytest.mark.parametrize(
    "name, fragment",
    [
        ("bad malformed TOML", "malformed TOML"),
        ("bad zero Kd", "Kd"),
        ("bad CLI option", "--frobnicate"),
    ],
)
def test_bad_input_as_typed(run, name, fragment):
    """A sample of the bad inputs with relative paths, from the scenario's folder: exit 2,
    one line, no traceback, no trace file."""
    directory, proc = run(name)
    assert_usage_error(proc.returncode, proc.stderr, fragment)
    assert not (directory / "x.csv").exists()


def test_horizon_with_too_many_steps(run):
    """t1 = 1e6 s at dt = 1e-6 s asks for 1e12 steps (a 16 TB trace): a bad input like any
    other, so it must be refused with exit 2 and one line, not crash in the allocator."""
    _, proc = run("too many steps")
    assert_usage_error(proc.returncode, proc.stderr)


# --- the matrix of bad inputs (same entry point, in-process) --------------------------------


BAD_SCENARIOS = {
    # unknown names, each message listing the valid choices
    "unknown plant": (_edit(BASE, "plant.name", "pendulum"), "inverted_pendulum"),
    "unknown controller": (_edit(BASE, "controller.name", "pd"), "pid_smc"),
    "unknown solver": (_edit(BASE, "simulation.solver", "rk5"), "tsit5"),
    "unknown switching": (_edit(BASE, "controller.switching", "sigmoid"), "tanh"),
    "unknown reference kind": (_edit(BASE, "reference.kind", "ramp"), "sine"),
    "unknown disturbance kind": (_edit(BASE, "disturbance.kind", "noise"), "pulse"),
    "unknown mode": (_edit(BASE, "simulation.mode", "realtime"), "sampled"),
    "unknown objective": (_edit(BASE, "tuning.objective", "mse"), "itae"),
    # unknown keys and tables
    "unknown key [plant]": (_edit(BASE, "plant.colour", 1.0), "name"),
    "unknown key [controller]": (_edit(BASE, "controller.colour", 1.0), "switching"),
    "unknown key [reference]": (_edit(BASE, "reference.colour", 1.0), "amplitude"),
    "unknown key [disturbance]": (_edit(BASE, "disturbance.colour", 1.0), "amplitude"),
    "unknown key [simulation]": (_edit(BASE, "simulation.colour", 1.0), "t1"),
    "unknown key [tuning]": (_edit(BASE, "tuning.colour", 1.0), "bounds"),
    "unknown key [robust]": (_edit(BASE, "robust.colour", 1.0), "vary"),
    "unknown table": (_edit(BASE, "plots.colour", 1.0), "[simulation]"),
    "unknown plant parameter": (_edit(BASE, "plant.params", {"mass": 1.0}), "mu"),
    "unknown scale factor": (_edit(BASE, "plant.scale", {"mass": 1.1}), "mu"),
    "key of another reference kind": (_edit(BASE, "reference.value", 1.0), "amplitude"),
    # missing keys, tables and gains
    "missing plant name": (_edit(BASE, "plant.name", None), "'name'"),
    "missing t1": (_edit(BASE, "simulation.t1", None), "'t1'"),
    "missing dt": (_edit(BASE, "simulation.dt", None), "'dt'"),
    "missing table": ({k: v for k, v in BASE.items() if k != "controller"}, "[controller]"),
    "missing gain": (_edit(BASE, "controller.gains.ksc", None), "ksc"),
    # gains
    "infinite gain": (_edit(BASE, "controller.gains.Kp", math.inf), "finite"),
    "nan gain": (_edit(BASE, "controller.gains.k", math.nan), "finite"),
    "negative gain": (_edit(BASE, "controller.gains.Ki", -1.0), "Ki"),
    "zero Kd": (_edit(BASE, "controller.gains.Kd", 0.0), "Kd"),
    "gain not a number": (_edit(BASE, "controller.gains.Kp", "big"), "Kp"),
    "gain the controller lacks": (_edit(BASE, "controller.gains.lam", 1.0), "lam"),
    "pid_smc on the tank": (_edit(TANK, "controller.name", "pid_smc"), "pi_smc"),
    "tank pid with Kd": (
        _edit(TANK, "controller", {"name": "pid", "gains": {"Kp": 1.0, "Ki": 1.0, "Kd": 0.8}}),
        "Kd = 0",
    ),
    # controller settings
    "alpha out of range": (_edit(BASE, "controller.alpha", 3.0), "alpha"),
    "zero boundary": (_edit(BASE, "controller.boundary", 0.0), "boundary"),
    "negative u_limit": (_edit(BASE, "controller.u_limit", -1.0), "u_limit"),
    "motor on a non-cart plant": (_edit(BASE, "plant.motor", True), "motor"),
    "non-positive scale": (_edit(BASE, "plant.scale", {"mu": 0.0}), "scale"),
    # time grid
    "zero t1": (_edit(BASE, "simulation.t1", 0.0), "t1"),
    "negative t1": (_edit(BASE, "simulation.t1", -1.0), "t1"),
    "zero dt": (_edit(BASE, "simulation.dt", 0.0), "dt"),
    "negative dt": (_edit(BASE, "simulation.dt", -0.01), "dt"),
    "dt above t1": (_edit(BASE, "simulation.dt", 1.0), "exceed"),
    "t1 not a multiple of dt": (_edit(BASE, "simulation.t1", 0.505), "multiple"),
    "infinite t1": (_edit(BASE, "simulation.t1", math.inf), "t1"),
    "sample_time not a multiple": (
        _edit(_edit(BASE, "simulation.mode", "sampled"), "simulation.sample_time", 0.015),
        "sample_time",
    ),
    "sampled without sample_time": (
        _edit(_edit(BASE, "simulation.mode", "sampled"), "simulation.sample_time", None),
        "sample_time",
    ),
    "adaptive in sampled mode": (
        _edit(_edit(BASE, "simulation.mode", "sampled"), "simulation.solver", "adaptive"),
        "adaptive",
    ),
    "pulse narrower than dt": (
        _edit(BASE, "disturbance", {"kind": "pulse", "area": 1.0, "width": 0.001}),
        "width",
    ),
    # initial state
    "x0 too short": (_edit(BASE, "simulation.x0", [0.1]), "2 states"),
    "x0 too long": (_edit(BASE, "simulation.x0", [0.1, 0.0, 0.0]), "x1, x2"),
    "x0 not numbers": (_edit(BASE, "simulation.x0", ["a", 0.0]), "x0"),
    "x0 not finite": (_edit(BASE, "simulation.x0", [math.nan, 0.0]), "x0"),
    # tank: initial level and set-points inside the physical range
    "tank x0 below 0": (_edit(TANK, "simulation.x0", [-5.0]), "x0"),
    "tank x0 above H": (_edit(TANK, "simulation.x0", [100.0]), "x0"),
    "tank set-point below 0": (_edit(TANK, "reference.value", -1.0), "below 0"),
    "tank set-point above H": (_edit(TANK, "reference.value", 80.0), "70"),
    "tank set-point not holdable": (_edit(TANK, "reference.value", 10.0), "4.08"),
    "tank sine not holdable": (
        _edit(TANK, "reference", {"kind": "sine", "offset": 3.0, "amplitude": 2.0}),
        "4.08",
    ),
    # tuning
    "tuning bounds reversed": (_edit(BASE, "tuning.bounds", {"Kp": [5.0, 1.0]}), "Kp"),
    "tuning bound on a missing gain": (_edit(BASE, "tuning.bounds", {"lam": [1.0, 2.0]}), "lam"),
}


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_bad_scenario(case, tmp_path, cli):
    """Every invalid scenario exits 2 with one ``smcjax: error:`` line naming the problem
    (and, for a fixed set of choices, a valid one), without a traceback or any output."""
    data, fragment = BAD_SCENARIOS[case]
    path = write_scenario(tmp_path, data)
    done = cli("simulate", path, "--out", tmp_path / "o.csv")
    assert_usage_error(done.returncode, done.stderr, fragment)
    assert done.stdout == ""
    assert not (tmp_path / "o.csv").exists()


BAD_FILES = {
    "malformed TOML": ("[plant\nname = 1\n", None, "malformed TOML"),
    "TOML not a table": (
        "plant = 3\n[controller]\nname = 'none'\n[simulation]\nt1 = 1.0\ndt = 0.1\n",
        None,
        "[plant]",
    ),
    "missing scenario file": (None, None, "cannot read"),
    "gains wrong schema": (BASE, {"schema": "smcjax.gains/0", "gains": {"Kp": 1.0}}, "schema"),
    "gains not JSON": (BASE, "{'Kp': 1}", "not valid JSON"),
    "gains JSON a list": (BASE, "[1, 2]", "schema"),
    "gains non-finite": (BASE, '{"schema": "smcjax.gains/1", "gains": {"Kp": NaN}}', "Kp"),
    "gains infinite": (BASE, '{"schema": "smcjax.gains/1", "gains": {"Kp": Infinity}}', "Kp"),
    "gains not a number": (BASE, {"schema": GAINS_SCHEMA, "gains": {"Kp": "1"}}, "Kp"),
    "gains empty": (BASE, {"schema": GAINS_SCHEMA, "gains": {}}, "gains"),
    "gain the controller lacks": (BASE, {"schema": GAINS_SCHEMA, "gains": {"lam": 1.0}}, "lam"),
    "gains for another controller": (
        BASE,
        {"schema": GAINS_SCHEMA, "controller": "smc", "gains": {"Kp": 1.0}},
        "smc",
    ),
    "gains negative": (BASE, {"schema": GAINS_SCHEMA, "gains": {"Ki": -2.0}}, "Ki"),
    "gains zero Kd": (BASE, {"schema": GAINS_SCHEMA, "gains": {"Kd": 0.0}}, "Kd"),
    "missing gains file": (BASE, None, "cannot read"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_files(case, tmp_path, cli):
    """Unreadable or invalid scenario and GAINS.json files: exit 2, one line, no traceback."""
    scenario, gains, fragment = BAD_FILES[case]
    path = tmp_path / "scenario.toml"
    if scenario is not None:
        write_scenario(tmp_path, scenario)
    args = ["simulate", str(path), "--out", str(tmp_path / "o.csv")]
    if case == "missing gains file" or gains is not None:
        gains_path = tmp_path / "GAINS.json"
        if gains is not None:
            write_gains(tmp_path, gains)
        args += ["--gains", str(gains_path)]
    done = cli(*args)
    assert_usage_error(done.returncode, done.stderr, fragment)
    assert done.stdout == ""


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["simulate", "s.toml", "--out", "o.csv", "--frobnicate"], "--frobnicate"),
        (["--frobnicate", "simulate", "s.toml", "--out", "o.csv"], "--frobnicate"),
        (["frobnicate"], "frobnicate"),
        ([], "command"),
    ],
)
def test_usage_errors(args, fragment, cli):
    """argparse usage errors (unknown option or command, missing command): exit 2 and the
    same one-line ``smcjax: error:`` form."""
    done = cli(*args)
    assert_usage_error(done.returncode, done.stderr, fragment)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["simulate", "s.toml", "--out", "o.csv", "--mode", "realtime"], "sampled"),
        (["simulate", "s.toml"], "--out"),
    ],
)
def test_subcommand_usage_errors(args, fragment, cli):
    """Usage errors of the subcommand itself (bad --mode choice, missing --out): exit 2 with
    one argparse line naming the subcommand (``smcjax simulate: error: ...``)."""
    done = cli(*args)
    assert_usage_error(done.returncode, done.stderr, fragment, prefix="smcjax simulate: error:")


def test_demo_takes_the_subswarm_count_that_divides_its_particles():
    from smcjax._cli.main import build_parser

    args = build_parser().parse_args(["demo", "--particles", "4", "--subswarms", "2"])
    assert (args.particles, args.subswarms) == (4, 2)
    assert build_parser().parse_args(["demo"]).subswarms == 5


# --- smcjax check ----------------------------------------------------------------------------


def test_check_reports_what_would_run(tmp_path, capsys):
    """``check`` exits 0 and reports the resolved plant, controller, gains, steps, mode,
    tuning bounds and robust grid; ``--json`` gives the same report as one JSON object."""
    data = _edit(BASE, "robust", {"vary": {"mu": 0.1, "b": 0.2}, "aggregate": "mean"})
    data = _edit(data, "tuning.weights", {"chattering": 0.5})
    path = write_scenario(tmp_path, data)
    rc, out, err = run_main(["check", str(path)], capsys)
    assert rc == 0 and err == "", err
    lines = out.splitlines()
    assert lines[0] == f"{path}: valid"
    text = "\n".join(lines)
    for fragment in (
        "van_der_pol (states x1, x2",
        "pid_smc (switching sat, boundary 0.05, alpha 0.5, u_limit 200)",
        "Kp = 105, Ki = 8, Kd = 0.8, k = 35, ksc = 1.5 (from the scenario)",
        "rk4, continuous, dt = 0.01 s, t1 = 0.5 s: 50 steps",
        "Kp in [1, 300]; objective ise + 0.5 x chattering",
        "4 scenarios (corners of mu +-10 %, b +-20 %; 1 disturbance variant), aggregate mean",
    ):
        assert fragment in text, (fragment, text)
    rc, out, err = run_main(["check", str(path), "--json"], capsys)
    assert rc == 0 and len(out.splitlines()) == 1
    report = json.loads(out, parse_constant=_reject_non_json)
    assert report["simulation"]["steps"] == 50 and report["simulation"]["mode"] == "continuous"
    assert report["robust"]["scenarios"] == 4 and report["tuning"]["bounds"] == {"Kp": [1, 300]}
    assert report["plant"]["states"] == ["x1", "x2"] and report["notes"] == []


def test_check_counts_the_robust_grid_as_robust_tuning_builds_it(tmp_path, capsys):
    """The grid size ``check`` reports is the number of scenarios ``robust_grid`` makes, for
    corners and Latin-hypercube samples, with disturbance variants."""
    import smcjax as sj
    from smcjax._tuning.robust import robust_grid

    tables = (
        {"vary": {"mu": 0.1, "b": 0.1, "a": 0.05}},
        {"vary": {"mu": 0.1}, "samples": 7, "seed": 3},
        {
            "vary": {"mu": 0.1},
            "disturbances": [{"kind": "none"}, {"kind": "constant", "value": 1.0}],
        },
    )
    for robust in tables:
        path = write_scenario(tmp_path, _edit(BASE, "robust", robust))
        rc, out, _ = run_main(["check", str(path), "--json"], capsys)
        assert rc == 0
        grid = robust_grid(sj.load_scenario(path))
        assert json.loads(out)["robust"]["scenarios"] == grid.shape[0] * grid.shape[1]


def test_check_a_gains_file_against_the_scenario(tmp_path, capsys):
    """A gains file's gains are reported as the ones that would run; a gain outside its
    [tuning] bounds and a file tuned on another scenario are noted; exit 0."""
    import smcjax as sj
    from smcjax._spec.schema import gains_document

    path = write_scenario(tmp_path, BASE)
    other = sj.load_scenario(write_scenario(tmp_path, _edit(BASE, "simulation.t1", 1.0), "o.toml"))
    gains = {"Kp": 400.0, "Ki": 8.0, "Kd": 0.8, "k": 5.0, "ksc": 1.5}
    write_gains(tmp_path, gains_document(other, gains))
    rc, out, err = run_main(["check", str(path), str(tmp_path / "GAINS.json"), "--json"], capsys)
    assert rc == 0, err
    report = json.loads(out)
    assert report["gains"] == gains and report["gains_source"].endswith("GAINS.json")
    assert any("Kp = 400 lies outside its [tuning] bounds [1, 300]" in n for n in report["notes"])
    assert (
        "the gains were tuned on a scenario that differs from this one in [simulation]"
        in (report["notes"])
    )


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_check_refuses_every_bad_scenario(case, tmp_path, capsys):
    """``check`` refuses what ``simulate`` refuses, in the same one line, exit 2."""
    data, fragment = BAD_SCENARIOS[case]
    path = write_scenario(tmp_path, data)
    rc, out, err = run_main(["check", str(path)], capsys)
    assert_usage_error(rc, err, fragment)
    assert out == ""


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_check_refuses_every_bad_file(case, tmp_path, capsys):
    scenario, gains, fragment = BAD_FILES[case]
    path = tmp_path / "scenario.toml"
    if scenario is not None:
        write_scenario(tmp_path, scenario)
    args = ["check", str(path)]
    if case == "missing gains file" or gains is not None:
        if gains is not None:
            write_gains(tmp_path, gains)
        args.append(str(tmp_path / "GAINS.json"))
    rc, out, err = run_main(args, capsys)
    assert_usage_error(rc, err, fragment)
    assert out == ""


CHECK_VALUES = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1, 1e308, -1e308, 1e-300, 0.0, -0.0, 1e9]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.booleans(),
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), max_size=3),
    st.dictionaries(st.sampled_from(["Kp", "mu", "x", "kind"]), st.integers(-3, 3), max_size=2),
)


def _value_paths(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield (*prefix, key)
            yield from _value_paths(value, (*prefix, key))


@st.composite
def mutated_scenarios(draw):
    """BASE (or TANK) with 1 to 3 values inside its tables replaced, deleted or added (a
    table that is not a table: ``BAD_FILES``)."""
    data = copy.deepcopy(draw(st.sampled_from([BASE, TANK])))
    for _ in range(draw(st.integers(1, 3))):
        paths = [path for path in _value_paths(data) if len(path) > 1]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        how = draw(st.sampled_from(["replace", "delete", "add"]))
        if how == "replace":
            parent[path[-1]] = draw(CHECK_VALUES)
        elif how == "delete":
            del parent[path[-1]]
        elif isinstance(parent.get(path[-1]), dict):
            parent[path[-1]][draw(st.sampled_from(["colour", "Kp", "t1"]))] = draw(CHECK_VALUES)
    return data


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=mutated_scenarios())
def test_check_of_any_mutated_scenario_is_a_report_or_one_line(data):
    """Whatever the mutation, ``check`` exits 0 with a report of the scenario the schema
    loads, or 2 with one error line, and never raises; it exits 2 whenever the schema
    refuses the scenario."""
    import smcjax as sj

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scenario.toml"
        path.write_text(to_toml(data))
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(["check", str(path), "--json"])
            except SystemExit as stop:
                rc = stop.code
        try:
            scenario = sj.load_scenario(path)
        except sj.ConfigError:
            scenario = None
        if rc == 2:
            lines = err.getvalue().splitlines()
            assert len(lines) == 1 and lines[0].startswith("smcjax: error: "), err.getvalue()
            assert out.getvalue() == ""
        else:
            assert rc == 0, (rc, err.getvalue())
            assert scenario is not None, "check accepted a scenario the schema refuses"
            report = json.loads(out.getvalue(), parse_constant=_reject_non_json)
            assert report["simulation"]["steps"] == sj.build_closed_loop(scenario)[3].num_steps
            assert report["gains"] == dict(scenario.controller.gains)


def test_check_in_a_real_process(tmp_path):
    """One real ``python -m smcjax check`` (the refusals run in-process above)."""
    path = write_scenario(tmp_path, BASE)
    proc = smcjax_process(["check", str(path)], tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith(f"{path}: valid"), proc.stderr
    assert proc.stderr == ""


# --- progress, and the long simulate run in pieces -------------------------------------------


class FakeStream(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_line_on_a_terminal():
    """Nothing in the first 2 s; then one line redrawn in place at most every 0.1 s, with
    the time left at the rate since the first update, ended by a newline when done."""
    stream, clock = FakeStream(tty=True), FakeClock()
    line = ProgressLine(stream, clock=clock)
    line.update(10, 100, "simulate steps")
    clock.now += 1.9
    line.update(20, 100, "simulate steps")
    assert stream.getvalue() == ""
    clock.now += 0.2  # 2.1 s: drawn; 20 steps in 2.1 s since the first update, 70 to go
    line.update(30, 100, "simulate steps")
    assert stream.getvalue() == (
        "\r\x1b[K[########--------------------] simulate 30/100 steps  2 s, about 7 s left"
    )
    clock.now += 0.05  # too soon to redraw
    line.update(31, 100, "simulate steps")
    assert stream.getvalue().count("\r") == 1
    clock.now += 0.1
    line.update(40, 100, "simulate steps", "best 1.5")
    assert (
        stream.getvalue().count("\r") == 2 and "40/100 steps  best 1.5  2 s" in stream.getvalue()
    )
    clock.now += 0.01  # done: always drawn, then the newline
    line.update(100, 100, "simulate steps")
    assert stream.getvalue().endswith("100/100 steps  2 s\n")
    line.close()
    assert stream.getvalue().count("\n") == 1
    clock.now += 1.0  # the next phase counts rows: its rate from its own first update
    line.update(10, 1000, "write rows")
    clock.now += 1.0
    line.update(110, 1000, "write rows")
    assert stream.getvalue().endswith("write 110/1,000 rows  4 s, about 9 s left")


def test_progress_line_in_a_log():
    """Off a terminal: plain lines, the first after 2 s, then at most one per 30 s, and the
    last one when done; a run done within 2 s writes nothing."""
    stream, clock = FakeStream(tty=False), FakeClock()
    line = ProgressLine(stream, clock=clock)
    clock.now += 3.0
    line.update(1, 9, "iter")
    clock.now += 10.0
    line.update(2, 9, "iter")
    clock.now += 25.0
    line.update(3, 9, "iter")
    clock.now += 1.0
    line.update(9, 9, "iter")
    lines = stream.getvalue().splitlines()
    assert [text.split("] ")[1].split()[1] for text in lines] == ["1/9", "3/9", "9/9"]
    assert "\r" not in stream.getvalue()
    quick, clock = FakeStream(tty=False), FakeClock()
    line = ProgressLine(quick, clock=clock)
    clock.now += 1.5
    line.update(5, 5, "iter")
    assert quick.getvalue() == ""
    late = FakeStream(tty=False)
    line = ProgressLine(late, clock=clock)
    clock.now += 2.5
    line.update(5, 5, "iter")  # done after 2 s, but no line was due before: none
    assert late.getvalue() == ""


SAMPLED = _edit(_edit(BASE, "simulation.mode", "sampled"), "simulation.sample_time", 0.02)


@pytest.mark.parametrize("data", [BASE, SAMPLED], ids=["continuous", "sampled"])
def test_a_rollout_in_pieces_is_the_whole_rollout_bit_for_bit(data, tmp_path, monkeypatch):
    """With progress, a long rollout runs as pieces of the rollout's own program: every
    array of the solution and every metric equals the whole scan's exactly; progress counts
    the steps up to N."""
    import jax

    import smcjax as sj
    import smcjax._sim.simulate as simulate_module

    monkeypatch.setattr(simulate_module, "PROGRESS_MIN_STEPS", 10)
    monkeypatch.setattr(simulate_module, "PROGRESS_PIECES", 7)  # 50 steps: 7s and a 8
    scenario = sj.load_scenario(write_scenario(tmp_path, data))
    system, params, x0, config = sj.build_closed_loop(scenario)
    whole = sj.simulate(system, scenario.controller.gains, params, x0, config)
    reported = []
    pieces = sj.simulate(
        system,
        scenario.controller.gains,
        params,
        x0,
        config,
        progress=lambda *a: reported.append(a),
    )
    assert len(reported) > 2 and reported[-1] == (50, 50)
    assert [done for done, _ in reported] == sorted({done for done, _ in reported})
    leaves, piece_leaves = jax.tree.leaves(whole), jax.tree.leaves(pieces)
    assert len(leaves) == len(piece_leaves)
    for a, b in zip(leaves, piece_leaves, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def test_piece_lengths_cover_the_scan_without_one_step_pieces():
    from smcjax._sim.simulate import piece_lengths

    for length in (2, 3, 5, 7, 50, 97, 100, 1009, 10**6, 10**7 + 1):
        for pieces in (1, 7, 20, 100):
            lengths = piece_lengths(length, pieces)
            assert sum(lengths) == length and min(lengths) >= 2
            assert len(set(lengths)) <= 2


def test_simulate_draws_progress_on_stderr_and_keeps_stdout_for_json(
    tmp_path, capsys, monkeypatch
):
    """The CLI's long simulate reports its steps and the rows it writes on stderr; stdout
    holds the JSON only, and the trace is the one of a --quiet run."""
    import smcjax._cli._progress as progress_module
    import smcjax._sim.simulate as simulate_module

    monkeypatch.setattr(simulate_module, "PROGRESS_MIN_STEPS", 10)
    monkeypatch.setattr(progress_module, "DELAY_S", 0.0)
    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)
    path = write_scenario(tmp_path, BASE)
    loud, quiet = tmp_path / "loud.csv", tmp_path / "quiet.csv"
    rc, out, err = run_main(["simulate", str(path), "--out", str(loud), "--json"], capsys)
    assert rc == 0, err
    assert json.loads(out)["objective"] == "ise"
    assert "simulate " in err and "/50 steps" in err and "write 51/51 rows" in err
    rc, out, err = run_main(
        ["simulate", str(path), "--out", str(quiet), "--json", "--quiet"], capsys
    )
    assert rc == 0 and err == ""
    assert loud.read_text() == quiet.read_text()


def test_simulate_names_a_weighted_objective(tmp_path, capsys):
    """``cost`` is the weighted objective and ``objective`` says so; ``ise`` stays the ISE."""
    path = write_scenario(tmp_path, _edit(BASE, "tuning.weights", {"chattering": 0.1}))
    rc, out, err = run_main(["simulate", str(path), "--out", str(tmp_path / "t.csv")], capsys)
    assert rc == 0, err
    rows = dict(line.split(None, 1) for line in out.splitlines())
    assert rows["objective"] == "ise + 0.1 x chattering"
    cost, ise, chattering = (float(rows[k]) for k in ("cost", "ise", "chattering"))
    assert cost == pytest.approx(ise + 0.1 * chattering, rel=1e-5) and cost > ise


def test_check_a_gains_file_tuned_on_the_same_scenario_has_no_notes(tmp_path, capsys):
    """A GAINS.json as ``tune`` writes it for this scenario: nothing to note, even with other
    gains; another switching function in it is a [controller] difference."""
    import smcjax as sj
    from smcjax._spec.schema import gains_document

    path = write_scenario(tmp_path, BASE)
    scenario = sj.load_scenario(path)
    gains = {**scenario.controller.gains, "Kp": 150.0}
    write_gains(tmp_path, gains_document(scenario, gains))
    rc, out, err = run_main(["check", str(path), str(tmp_path / "GAINS.json"), "--json"], capsys)
    assert rc == 0, err
    assert json.loads(out)["notes"] == [] and json.loads(out)["gains"]["Kp"] == 150.0
    other = sj.load_scenario(
        write_scenario(tmp_path, _edit(BASE, "controller.switching", "tanh"), "o.toml")
    )
    write_gains(tmp_path, gains_document(other, gains))
    rc, out, err = run_main(["check", str(path), str(tmp_path / "GAINS.json"), "--json"], capsys)
    assert rc == 0, err
    assert json.loads(out)["notes"] == [
        "the gains were tuned on a scenario that differs from this one in [controller]"
    ]
