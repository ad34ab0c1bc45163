"""Helpers of the bridge tests: gains documents, the command line, free loopback ports."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"
if importlib.util.find_spec("smcjax") is None:  # not installed: use the checkout
    sys.path.insert(0, str(SRC))

#: Gains that keep the sampled loop (Ts = 0.1 s) well inside its stability region:
#: k Ts = 0.5 < 1, so s_{k+1} ~ (1 - k Ts) s_k contracts without alternating.
STABLE_GAINS = {"Kp": 10.0, "Ki": 2.0, "k": 5.0, "ksc": 1.5}
#: The rig's pump (1500 LPH) rather than Table 5.1's 400 LPH, which holds only 4.08 cm.
RIG_PARAMS = {"R": 17.5, "H": 70.0, "discharge": 55.0, "F_in_max": 416.6667}


def scenario_dict(
    gains: dict | None = None,
    *,
    params: dict | None = None,
    reference: dict | None = None,
    t1: float = 200.0,
    switching: str = "sat",
    boundary: float = 0.5,
) -> dict:
    """A fully resolved conical-tank scenario, as ``smcjax tune`` writes it into GAINS.json."""
    gains = dict(STABLE_GAINS if gains is None else gains)
    return {
        "plant": {
            "name": "conical_tank",
            "params": {**RIG_PARAMS, "leak": 0.0, "leak_start": 0.0, **(params or {})},
            "scale": {},
        },
        "controller": {
            "name": "pi_smc",
            "gains": gains,
            "alpha": 0.5,
            "switching": switching,
            "boundary": boundary,
            "u_limit": None,
        },
        "reference": reference or {"kind": "constant", "value": 30.0},
        "disturbance": {"kind": "none"},
        "simulation": {
            "t1": t1,
            "dt": 0.01,
            "x0": [10.0],
            "solver": "rk4",
            "mode": "sampled",
            "sample_time": 0.1,
        },
    }


def gains_document(gains: dict | None = None, **scenario_kwargs) -> dict:
    """A GAINS.json document (schema smcjax.gains/1) around :func:`scenario_dict`."""
    scenario = scenario_dict(gains, **scenario_kwargs)
    return {
        "schema": "smcjax.gains/1",
        "smcjax_version": "0.1.0",
        "controller": "pi_smc",
        "gains": dict(scenario["controller"]["gains"]),
        "cost": 12.3,
        "objective": "ise",
        "algorithm": "mpso",
        "seed": 0,
        "history": [],
        "timing": {"compile_s": 1.0, "run_s": 0.5, "rollouts": 4500, "steps_per_rollout": 1000},
        "scenario": scenario,
    }


@dataclass(frozen=True)
class CliResult:
    """What an in-process ``smcjax`` call returned and printed."""

    code: int
    out: str
    err: str

    @property
    def errors(self) -> list[str]:
        """The ``error:`` lines on stderr (``smcjax: error:`` or argparse's)."""
        return [line for line in self.err.splitlines() if "error:" in line]


def cli(*args) -> CliResult:
    """Run ``smcjax ARGS`` in this process (argparse's exits caught), capturing its output."""
    from smcjax._cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 1
    return CliResult(code, out.getvalue(), err.getvalue())


def assert_one_error_line(result: CliResult, *fragments: str) -> str:
    """Exit 2 with exactly one short error line holding ``fragments``; the line."""
    assert result.code == 2, (result.code, result.err)
    assert "Traceback" not in result.err + result.out
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0], result.err
    assert len(lines[0]) < 400, lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


CLI = [sys.executable, "-m", "smcjax"]


def cli_env() -> dict:
    """The environment for CLI subprocesses: the checkout's src first, no JAX GPU probing."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.setdefault("JAX_PLATFORMS", "cpu")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_cli(*args: str, timeout: float = 60.0, cwd: Path | None = None):
    """Run ``smcjax ARGS`` to completion and return the CompletedProcess (text)."""
    return subprocess.run(
        [*CLI, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=cli_env(),
        cwd=cwd,
    )


def start_cli(*args: str, cwd: Path | None = None) -> subprocess.Popen:
    """Start ``smcjax ARGS`` in the background (stdout piped, text, line buffered)."""
    return subprocess.Popen(
        [*CLI, *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        bufsize=1,
        env=cli_env(),
        cwd=cwd,
    )


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (bind to port 0, read it back, release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def wait_for_line(process: subprocess.Popen, fragment: str, timeout: float = 60.0) -> str:
    """Read the process's stdout until a line contains ``fragment`` (or fail after timeout)."""
    import queue
    import threading

    lines: queue.Queue = queue.Queue()

    def pump() -> None:
        for line in process.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + timeout
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"no line with {fragment!r} within {timeout} s")
        try:
            line = lines.get(timeout=remaining)
        except queue.Empty:
            continue
        if line is None:
            raise AssertionError(f"the process ended before printing {fragment!r}")
        if fragment in line:
            return line


def log_rows(path: Path) -> int:
    """Completed rows in a CSV log (0 if it does not exist yet)."""
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except FileNotFoundError:
        return 0
