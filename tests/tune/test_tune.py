"""The tuning driver: reproducibility, checkpoints, and that tuning actually helps."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import smcjax as sj
import smcjax._tuning.tune as _tune
from smcjax._tuning.tune import tune

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"


@pytest.fixture(scope="module")
def short_vdp():
    """The thesis's Van der Pol scenario on a 2 s horizon (same laws, cheaper rollouts)."""
    return sj.load_scenario(VDP).replace(t1=2.0)


SMALL = dict(particles=12, subswarms=3, iterations=6, checkpoint_every=2)


def test_same_seed_same_gains_bit_for_bit(short_vdp):
    """Two runs with one seed give identical gains and histories; another seed differs."""
    a = tune(short_vdp, seed=3, **SMALL)
    b = tune(short_vdp, seed=3, **SMALL)
    c = tune(short_vdp, seed=4, **SMALL)
    assert a.gains == b.gains and a.history == b.history
    assert a.gains != c.gains
    assert all(np.diff(a.history) <= 0), "the best cost never increases"


def test_resume_equals_uninterrupted(short_vdp, tmp_path):
    """Stopping after a checkpoint and resuming reaches exactly the uninterrupted result."""
    full = tune(short_vdp, seed=1, **SMALL)
    ckpt = tmp_path / "run.npz"

    def stop_after_first_chunk(iteration, best, rate):
        if iteration == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(short_vdp, seed=1, checkpoint=ckpt, progress=stop_after_first_chunk, **SMALL)
    resumed = tune(short_vdp, seed=1, checkpoint=ckpt, resume=True, **SMALL)
    assert resumed.gains == full.gains
    assert resumed.history == full.history


def test_checkpoint_of_another_run_is_refused(short_vdp, tmp_path):
    ckpt = tmp_path / "run.npz"
    tune(short_vdp, seed=1, checkpoint=ckpt, **SMALL)
    with pytest.raises(sj.ConfigError, match="another tuning run"):
        tune(short_vdp, seed=2, checkpoint=ckpt, resume=True, **SMALL)


def test_tuned_gains_beat_the_thesis_gains():
    """On the thesis's own Van der Pol scenario (10 s, ISE), MPSO beats Kp=105, Ki=8, Kd=0.8,
    k=35, ksc=1.5 under the same objective."""
    scenario = sj.load_scenario(VDP)
    system, params, x0, config = sj.build_closed_loop(scenario)
    thesis = sj.simulate(system, scenario.controller.gains, params, x0, config, save_trace=False)
    thesis_cost = float(thesis.metrics["ise"])
    result = tune(scenario, particles=20, subswarms=4, iterations=20, seed=0)
    assert np.isfinite(result.cost)
    assert result.cost < thesis_cost
    for name, (lo, hi) in scenario.tuning.bounds.items():
        assert lo <= result.gains[name] <= hi


def short_scenario_file(tmp_path):
    text = VDP.read_text().replace("t1 = 10.0", "t1 = 2.0")
    path = tmp_path / "vdp.toml"
    path.write_text(text)
    return path


def test_cli_tune_writes_gains_whose_cost_simulate_reproduces(tmp_path, cli):
    """GAINS.json's cost equals what `smcjax simulate --gains` reports for those gains."""
    scenario = short_scenario_file(tmp_path)
    tuned = cli(
        "tune",
        scenario,
        "--particles",
        10,
        "--subswarms",
        2,
        "--iterations",
        4,
        "--out",
        "gains.json",
        "--plot",
        "conv.png",
        cwd=tmp_path,
    )
    assert tuned.returncode == 0, tuned.stderr
    doc = json.loads((tmp_path / "gains.json").read_text())
    assert doc["schema"] == "smcjax.gains/1"
    for key in (
        "scenario",
        "controller",
        "gains",
        "cost",
        "history",
        "algorithm",
        "seed",
        "smcjax_version",
        "timing",
    ):
        assert key in doc
    assert set(doc["timing"]) >= {"compile_s", "run_s", "rollouts", "steps_per_rollout"}
    assert doc["timing"]["rollouts"] == 40 and doc["timing"]["steps_per_rollout"] == 200
    assert len(doc["history"]) == 4
    assert (tmp_path / "conv.png").stat().st_size > 1000
    sim = cli(
        "simulate", scenario, "--gains", "gains.json", "--out", "t.csv", "--json", cwd=tmp_path
    )
    assert sim.returncode == 0, sim.stderr
    reported = json.loads(sim.stdout)
    assert reported["cost"] == pytest.approx(doc["cost"], rel=1e-12)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("Kp = [1.0, 300.0]", "Kp = [300.0, 1.0]"), "must be below"),
        (("Kp = [1.0, 300.0]", "Kx = [1.0, 300.0]"), "does not have"),
        (('objective = "ise"', 'objective = "mse"'), "valid: ise"),
    ],
)
def test_cli_tune_rejects_bad_tuning_tables(tmp_path, cli, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(VDP.read_text().replace(*edit))
    proc = cli("tune", path, "--out", "g.json", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.startswith("smcjax: error:") and message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--particles", "0"], "particles"),
        (["--particles", "10", "--subswarms", "3"], "subswarms must divide"),
        (["--algorithm", "ga"], "valid: mpso, pso"),
        (["--iterations", "0"], "iterations"),
        (["--resume"], "--checkpoint"),
    ],
)
def test_cli_tune_rejects_bad_options(tmp_path, cli, options, message):
    proc = cli("tune", VDP, "--out", "g.json", *options, cwd=tmp_path)
    assert proc.returncode == 2
    # Range errors are argparse usage errors of the subcommand ("smcjax tune: error: ...").
    assert proc.stderr.startswith(("smcjax: error:", "smcjax tune: error:"))
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_ctrl_c_leaves_a_checkpoint_to_resume(tmp_path, cli):
    """SIGINT mid-run exits 130 with the resume command; resuming equals an uninterrupted run.
    The interrupted run is this module's one real ``python -m smcjax`` process (a signal to
    a process of its own); the resumed and the uninterrupted runs go in-process."""
    scenario = short_scenario_file(tmp_path)
    common = ["--particles", 10, "--subswarms", 2, "--iterations", 1000]
    # A checkpoint every iteration (~10 ms each) keeps the interrupted run going for seconds
    # after the first one; the others write theirs every 10 (the default): chunks do not change
    # the search.
    every = ["--checkpoint-every", 1]
    ckpt = tmp_path / "ck.npz"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "smcjax",
            "tune",
            scenario,
            "--out",
            "a.json",
            "--checkpoint",
            ckpt,
            *map(str, common + every),
        ],
        cwd=tmp_path,
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 300
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, "the run should still have been going when interrupted"
    assert "--resume" in stderr
    resumed = cli(
        "tune",
        scenario,
        "--out",
        "a.json",
        "--checkpoint",
        ckpt,
        "--resume",
        *common,
        cwd=tmp_path,
    )
    assert resumed.returncode == 0, resumed.stderr
    uninterrupted = cli("tune", scenario, "--out", "b.json", *common, cwd=tmp_path)
    assert uninterrupted.returncode == 0, uninterrupted.stderr
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert a["gains"] == b["gains"] and a["history"] == b["history"]


# --- the command's report: JSON, the objective's name, gains on their bounds ----------------

SWARM = ("--particles", "4", "--subswarms", "2", "--iterations", "2")


def run_main(args, capsys):
    """``smcjax ARGS`` in-process: ``(exit status, stdout, stderr)``."""
    from smcjax._cli.main import main

    try:
        rc = main([str(a) for a in args])
    except SystemExit as stop:
        rc = stop.code
    out, err = capsys.readouterr()
    return rc, out, err


def weighted_scenario_file(tmp_path):
    """The short Van der Pol scenario with the objective ise + 0.1 x chattering."""
    path = short_scenario_file(tmp_path)
    text = path.read_text().replace(
        'objective = "ise"', 'objective = "ise"\nweights = { chattering = 0.1 }'
    )
    path.write_text(text)
    return path


def test_cli_tune_json_names_the_weighted_cost_and_its_ise(tmp_path, capsys):
    """``--json`` prints one JSON object and nothing else on stdout: the gains, the weighted
    cost named with its terms, and the plain ISE beside it, which is ``simulate``'s ISE of
    those gains. The text summary names the same cost and ISE."""
    scenario = weighted_scenario_file(tmp_path)
    out_file = tmp_path / "G.json"
    rc, out, err = run_main(["tune", scenario, *SWARM, "--out", out_file, "--json"], capsys)
    assert rc == 0, err
    assert len(out.splitlines()) == 1
    report = json.loads(out)
    document = json.loads(out_file.read_text())
    assert report["gains"] == document["gains"] and report["cost"] == document["cost"]
    assert report["objective"] == "ise + 0.1 x chattering"
    assert report["tuned"] == ["Kp", "Ki", "Kd", "k", "ksc"] and report["particles"] == 4
    assert set(report["timing"]) >= {"compile_s", "run_s", "rollouts_per_s"}
    rc, simulated, err = run_main(
        ["simulate", scenario, "--gains", out_file, "--out", tmp_path / "t.csv", "--json"], capsys
    )
    assert rc == 0, err
    simulated = json.loads(simulated)
    assert report["ise"] == simulated["ise"] and report["cost"] != report["ise"]
    assert simulated["cost"] == pytest.approx(report["cost"], rel=1e-12)
    rc, out, err = run_main(["tune", scenario, *SWARM, "--out", out_file, "--quiet"], capsys)
    assert rc == 0, err
    assert f"cost (ise + 0.1 x chattering) {report['cost']:.8g}  (ise {report['ise']:.8g})" in out


def test_cli_tune_warns_of_gains_on_their_bounds_and_keeps_them(tmp_path, capsys, monkeypatch):
    """A gain within the tolerance of a bound is one stderr line each (stdout keeps the JSON)
    and an ``at_bounds`` entry; the gains are written all the same. A tolerance of half the
    range puts every gain on a bound."""
    import smcjax._tuning.tune as tune_module

    monkeypatch.setattr(tune_module, "AT_BOUND_TOLERANCE", 0.5)
    scenario = short_scenario_file(tmp_path)
    out_file = tmp_path / "G.json"
    rc, out, err = run_main(["tune", scenario, *SWARM, "--out", out_file, "--json"], capsys)
    assert rc == 0, err
    report = json.loads(out)
    names = [entry["gain"] for entry in report["at_bounds"]]
    assert set(names) == set(report["tuned"])
    warnings = [line for line in err.splitlines() if line.startswith("smcjax: warning: ")]
    assert len(warnings) == len(report["at_bounds"])
    assert all("[tuning] bound" in line for line in warnings)
    assert json.loads(out_file.read_text())["gains"] == report["gains"]


@pytest.mark.parametrize(
    ("value", "log", "expected"),
    [
        (1.0, False, ["lower"]),
        (1.0 + 0.999e-3 * 99.0, False, ["lower"]),
        (1.0 + 1.001e-3 * 99.0, False, []),
        (50.0, False, []),
        (100.0, False, ["upper"]),
        (100.0 * 10 ** (-0.999e-3 * 2), True, ["upper"]),  # log10 range 2
        (100.0 * 10 ** (-1.001e-3 * 2), True, []),
        (1.0 + 0.999e-3 * 99.0, True, []),  # near lo on a linear scale, not on a log one
    ],
)
def test_gains_at_bounds_measures_in_search_coordinates(value, log, expected):
    data = sj.load_scenario(VDP).to_dict()
    data["tuning"]["bounds"] = {"Kp": [1.0, 100.0]}
    data["tuning"]["log_scale"] = ["Kp"] if log else []
    scenario = sj.scenario_from_dict(data)
    found = _tune.gains_at_bounds(scenario, {**scenario.controller.gains, "Kp": value})
    assert [entry["bound"] for entry in found] == expected
    for entry in found:
        assert entry["gain"] == "Kp" and entry["value"] == value
        assert entry["limit"] == {"lower": 1.0, "upper": 100.0}[entry["bound"]]


def test_host_steps_run_the_search_of_compiled_chunks(short_vdp):
    """The one tuning loop with either stepper: the same keys, swarm and updates, so the same
    search up to the costs' rounding (HostSteps evaluates them outside the compiled scan);
    with CompiledChunks it is ``tune`` itself (the programs of the first test here)."""
    names, bounds = _tune.search_bounds(short_vdp)
    optimizer = _tune.make_optimizer("mpso", bounds, 12, 3, 6)
    compiled = _tune.CompiledChunks(optimizer, sj.make_cost(short_vdp), 3, 1, 2)
    host = _tune.HostSteps(optimizer, sj.swarm_cost(short_vdp), 3)
    a_state, a_history, _ = _tune.swarm_search(compiled, 6, 2)
    b_state, b_history, _ = _tune.swarm_search(host, 6, 4)  # chunks of 4 and 2
    expected = tune(short_vdp, seed=3, **SMALL)
    assert expected.history == a_history
    assert expected.gains == _tune.tuned_gains(short_vdp, names, a_state.best_position)
    np.testing.assert_allclose(b_history, a_history, rtol=1e-9)
    np.testing.assert_allclose(b_state.best_position, a_state.best_position, rtol=1e-9)
