"""Several processes: two ``smcjax tune --distributed`` processes on 127.0.0.1 find what one
process finds, process 0 alone writes, and a peer that dies or falls silent ends the other
within the heartbeat timeout with one line and exit status 3 (docs/scaling.md).

Each process is a real ``python -m smcjax`` (JAX's multi-controller runtime is joined once per
process, before JAX computes anything), with one CPU device each, so that the two processes
shard the swarm over two devices as two hosts of one core would.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import smcjax as sj

ROOT = Path(__file__).resolve().parents[2]
TANK = ROOT / "examples" / "conical_tank_leak.toml"
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
# A robust grid of two tank radii; a small swarm whose best cost moves in these 6 iterations.
ROBUST = "\n[robust]\nvary = { R = 0.1 }\n"
SWARM = (
    "--particles", "8", "--subswarms", "2", "--iterations", "6", "--checkpoint-every", "3",
    "--seed", "6", "--robust", "--quiet",
)  # fmt: skip
# Well within the done criterion (60 s): a peer's death ends the other at once or, where the
# peer falls silent, after the heartbeat timeout.
LOST_WITHIN_S = 60.0
# One CPU device per process: XLA_FLAGS (this process's, with its device count) is left out
# so that each child's ``import smcjax`` sets its own from SMCJAX_HOST_DEVICES. No cluster
# environment: the settings come from the flags.
ENV = {
    **{
        name: value
        for name, value in os.environ.items()
        if name != "XLA_FLAGS" and not name.startswith(("SLURM_", "OMPI_", "PMI_"))
    },
    "PYTHONPATH": str(ROOT / "src"),
    "SMCJAX_HOST_DEVICES": "1",
    "JAX_PLATFORMS": "cpu",
}


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def launch(args, cwd: Path, env=None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "smcjax", *map(str, args)],
        cwd=cwd,
        env=env or ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def distributed(port: int, process: int, count: int = 2) -> list:
    return [
        "--distributed",
        "--coordinator",
        f"127.0.0.1:{port}",
        "--num-processes",
        count,
        "--process-id",
        process,
    ]


@pytest.fixture(scope="module")
def tank_robust(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "tank_robust.toml"
    path.write_text(TANK.read_text() + ROBUST)
    return path


@pytest.fixture(scope="module")
def two_processes(tmp_path_factory, tank_robust):
    """A robust tank tune over two processes: process 0 with ``--out G.json --checkpoint
    ck.npz``, process 1 with the same ``--out`` (which it must not write) and a checkpoint of
    its own, ``ck.{process}.npz``."""
    port = free_port()
    folders = [tmp_path_factory.mktemp(f"process{i}") for i in range(2)]
    checkpoints = ["ck.npz", "ck.{process}.npz"]
    runs = [
        launch(
            [
                "tune",
                tank_robust,
                *SWARM,
                "--json",
                "--out",
                "G.json",
                "--checkpoint",
                checkpoints[i],
                *distributed(port, i),
            ],
            folders[i],
        )
        for i in range(2)
    ]
    done = []
    for run in runs:
        stdout, stderr = run.communicate(timeout=300)
        done.append((run.returncode, stdout, stderr))
    return folders, done


def test_two_processes_tune_as_one(two_processes, tank_robust, tmp_path, cli):
    """The distributed tune's gains, cost and history are the one-process tune's (the
    default one: the robust grid on one device), to the last bits that another
    vectorisation of a device's smaller block could change (bit for bit where measured)."""
    folders, done = two_processes
    assert [status for status, _, _ in done] == [0, 0], [err for _, _, err in done]
    distributed = json.loads((folders[0] / "G.json").read_text())
    one = cli("tune", tank_robust, *SWARM, "--out", tmp_path / "G.json")
    assert one.returncode == 0, one.stderr
    single = json.loads((tmp_path / "G.json").read_text())
    assert distributed["timing"]["devices"] == 2 and single["timing"]["devices"] == 1
    assert len(set(single["history"])) > 1  # the swarm moved: the histories say something
    assert distributed["gains"].keys() == single["gains"].keys()
    for name, value in single["gains"].items():
        assert distributed["gains"][name] == pytest.approx(value, rel=1e-12, abs=0.0), name
    assert distributed["cost"] == pytest.approx(single["cost"], rel=1e-12, abs=0.0)
    np.testing.assert_allclose(distributed["history"], single["history"], rtol=1e-12, atol=0)


def test_process_zero_alone_writes_and_reports(two_processes):
    folders, done = two_processes
    (_, stdout0, stderr0), (_, stdout1, stderr1) = done
    assert sorted(p.name for p in folders[0].iterdir()) == ["G.json", "ck.npz"]
    assert sorted(p.name for p in folders[1].iterdir()) == ["ck.1.npz"]  # its own only
    report = json.loads(stdout0)
    assert report["out"] == "G.json" and report["timing"]["devices"] == 2
    assert stdout1 == "" and stderr0 == "" and stderr1 == ""  # Gloo's notices dropped too
    # Every process gathered the whole swarm for its checkpoint: the two are the same.
    with np.load(folders[0] / "ck.npz") as zero, np.load(folders[1] / "ck.1.npz") as one:
        assert zero.files == one.files
        for name in zero.files:
            np.testing.assert_array_equal(zero[name], one[name], err_msg=name)


@pytest.fixture(scope="module")
def vdp_short(tmp_path_factory) -> Path:
    """A cheap scenario for the runs that are killed: Van der Pol over 0.2 s."""
    document = sj.load_scenario(VDP).to_dict()
    document["simulation"]["t1"] = 0.2
    path = tmp_path_factory.mktemp("vdp") / "vdp_short.toml"
    path.write_text(tomli_w.dumps(document))
    return path


def start_endless_pair(scenario: Path, base: Path, extra=()):
    """Two processes of a tune that would run for days, once both are iterating."""
    port = free_port()
    folders = [base / f"p{i}" for i in range(2)]
    runs = []
    for i, folder in enumerate(folders):
        folder.mkdir()
        runs.append(
            launch(
                [
                    "tune",
                    scenario,
                    "--particles",
                    "8",
                    "--subswarms",
                    "2",
                    "--iterations",
                    "1000000",
                    "--checkpoint-every",
                    "1",
                    "--checkpoint",
                    "ck.{process}.npz",
                    "--out",
                    "G.json",
                    "--quiet",
                    *extra,
                    *distributed(port, i),
                ],
                folder,
            )
        )
    deadline = time.monotonic() + 240
    while not all((f / f"ck.{i}.npz").exists() for i, f in enumerate(folders)):
        assert all(run.poll() is None for run in runs), [run.communicate() for run in runs]
        assert time.monotonic() < deadline, "the two processes did not start iterating"
        time.sleep(0.2)
    return runs


def wait_for_the_survivor(survivor: subprocess.Popen) -> tuple[float, str, str]:
    begin = time.monotonic()
    stdout, stderr = survivor.communicate(timeout=LOST_WITHIN_S + 30)
    return time.monotonic() - begin, stdout, stderr


def assert_lost(status, stdout, stderr, process: int) -> None:
    assert status == 3, stderr
    assert stdout == ""
    assert stderr.count("\n") == 1, stderr
    assert stderr.startswith(f"smcjax: error: process {process} of 2 lost contact with the other")


@pytest.mark.slow
def test_a_killed_coordinator_ends_the_other_in_one_line(vdp_short, tmp_path):
    """``kill -9`` of process 0, which also runs the coordination service (JAX's runtime
    then aborts the other process, or its collective fails, whichever comes first): process
    1 ends at once, exit status 3, one line. The killed supervisor takes its worker with it
    (else process 1 would go on iterating)."""
    runs = start_endless_pair(vdp_short, tmp_path)
    runs[0].send_signal(signal.SIGKILL)
    elapsed, stdout, stderr = wait_for_the_survivor(runs[1])
    runs[0].communicate(timeout=10)
    assert elapsed < LOST_WITHIN_S
    assert_lost(runs[1].returncode, stdout, stderr, 1)


def children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(child) for child in text.split()]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
def test_a_silent_process_ends_the_other_after_the_heartbeat_timeout(vdp_short, tmp_path):
    """Process 1 stopped (``SIGSTOP``: no error, no closed connection, no heartbeat, as a
    host that hangs or drops off the network): the coordination service in process 0 misses
    its heartbeats, and process 0 ends within the heartbeat timeout with one line and exit
    status 3, no hang."""
    heartbeat = 5
    runs = start_endless_pair(vdp_short, tmp_path, ["--heartbeat-timeout", heartbeat])
    stopped = [*children(runs[1].pid), runs[1].pid]
    for pid in stopped:
        os.kill(pid, signal.SIGSTOP)
    try:
        elapsed, stdout, stderr = wait_for_the_survivor(runs[0])
    finally:
        for pid in stopped:
            os.kill(pid, signal.SIGKILL)
        runs[1].communicate(timeout=10)
    assert elapsed < heartbeat + 15
    assert_lost(runs[0].returncode, stdout, stderr, 0)


def test_without_a_cluster_to_detect_the_settings_are_asked_for(vdp_short, tmp_path):
    """``--distributed`` alone, outside Slurm, Open MPI and the other clusters JAX detects:
    one line naming the flags to give, exit status 2, from the supervised worker."""
    run = launch(["tune", vdp_short, "--distributed", "--out", "G.json"], tmp_path)
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 2, stderr
    assert stdout == "" and stderr.count("\n") == 1
    assert stderr.startswith("smcjax: error: found no cluster (Slurm, Open MPI, ...) to take ")
    assert "give --coordinator HOST:PORT, --num-processes N and --process-id I" in stderr
    assert not (tmp_path / "G.json").exists()


def test_a_coordinator_that_never_comes_is_one_line_after_the_init_timeout(vdp_short, tmp_path):
    """Process 1 of 2 alone: JAX's runtime gives up after ``--init-timeout`` (and aborts the
    worker); the supervisor's one line names the coordinator, exit status 3, no hang."""
    port = free_port()
    run = launch(
        ["tune", vdp_short, "--out", "G.json", *distributed(port, 1), "--init-timeout", 2],
        tmp_path,
    )
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 3, stderr
    assert stdout == ""
    assert stderr == (
        "smcjax: error: could not join the other processes within the --init-timeout (2 s): "
        f"is process 0 running and reachable at 127.0.0.1:{port}?\n"
    )


# Forward mode compiles in about half the time of reverse mode here (the same derivative).
REFINE = ("--steps", 5, "--gradient", "forward")


@pytest.mark.slow
def test_a_robust_refinement_over_two_processes(vdp_short, tmp_path, cli):
    """``refine --robust --distributed``: the grid's 4 variants over the two processes'
    devices, the one-process refinement's gains and history (to the last bits a sharded
    grid may change, docs/scaling.md), process 0 alone writing."""
    document = sj.load_scenario(vdp_short).to_dict()
    document["robust"] = {"vary": {"mu": 0.1, "b": 0.1}}
    scenario = tmp_path / "vdp_robust.toml"
    scenario.write_text(tomli_w.dumps(document))
    tuned = cli(
        "tune", scenario, "--particles", 4, "--subswarms", 2, "--iterations", 2, "--quiet",
        "--out", tmp_path / "G.json",
    )  # fmt: skip
    assert tuned.returncode == 0, tuned.stderr
    port = free_port()
    folders = [tmp_path / f"p{i}" for i in range(2)]
    runs = []
    for i, folder in enumerate(folders):
        folder.mkdir()
        (folder / "G.json").write_bytes((tmp_path / "G.json").read_bytes())
        refine = ["refine", "G.json", "--robust", *REFINE, "--quiet", "--json"]
        runs.append(launch([*refine, "--out", "R.json", *distributed(port, i)], folder))
    done = [run.communicate(timeout=300) for run in runs]
    assert [run.returncode for run in runs] == [0, 0], [err for _, err in done]
    one = cli("refine", tmp_path / "G.json", "--robust", *REFINE, "--out", tmp_path / "R.json")
    assert one.returncode == 0, one.stderr
    assert json.loads(done[0][0])["timing"]["devices"] == 2 and done[1] == ("", "")
    assert not (folders[1] / "R.json").exists()
    distributed_run = json.loads((folders[0] / "R.json").read_text())
    single = json.loads((tmp_path / "R.json").read_text())
    for name, value in single["gains"].items():
        assert distributed_run["gains"][name] == pytest.approx(value, rel=1e-12, abs=0.0)
    np.testing.assert_allclose(
        distributed_run["refinement"]["history"],
        single["refinement"]["history"],
        rtol=1e-12,
        atol=0,
    )


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (
            # Process 1 cannot write its own output: it says why, process 0 that it refused.
            [[], ["--out", "/proc/version/G.{process}.json"]],
            [
                "smcjax: error: process 1 of 2 refused its arguments (its own error says why); "
                "every process stops",
                "smcjax: error: --out '/proc/version/G.1.json': ",
            ],
        ),
        (
            # Another seed on process 1: both stop before tuning, naming it.
            [[], ["--seed", "1"]],
            2
            * [
                "smcjax: error: the processes disagree on the tuning run (scenario, swarm, "
                "seed, cost, devices or checkpointing): process 1 differs from process 0; start "
                "every process with the same command and files"
            ],
        ),
    ],
    ids=["refused", "disagree"],
)
def test_processes_stop_together_on_bad_input(vdp_short, tmp_path, extra, expected):
    """Bad input on one process ends every process with exit status 2 and one line each,
    instead of the others waiting for it."""
    port = free_port()
    runs = [
        launch(
            ["tune", vdp_short, "--quiet", "--out", "G.json", *extra[i], *distributed(port, i)],
            tmp_path,
        )
        for i in range(2)
    ]
    done = [run.communicate(timeout=300) for run in runs]
    assert [run.returncode for run in runs] == [2, 2], done
    for (stdout, stderr), start in zip(done, expected, strict=True):
        assert stdout == "" and stderr.count("\n") == 1, stderr
        assert stderr.startswith(start), stderr
    assert not (tmp_path / "G.json").exists()
