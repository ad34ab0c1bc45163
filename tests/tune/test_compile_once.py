"""Compile once: repeated calls on scenarios of the same structure reuse their programs, and
a second process loads them from the persistent cache (``SMCJAX_CACHE_DIR``).

Counted, not timed: ``smcjax._jax_setup.compile_events`` counts what XLA compiled."""

import os
import re
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._jax_setup import cache_dir, compile_events
from smcjax._tuning.tune import tune

ROOT = Path(__file__).resolve().parents[2]
# A cheap closed loop (the PID baseline on Van der Pol, 20 steps) keeps compilation short.
SCENARIO = {
    "plant": {"name": "van_der_pol"},
    "controller": {"name": "pid", "gains": {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0}},
    "reference": {"kind": "sine", "amplitude": 0.5, "omega": 2.0},
    "disturbance": {"kind": "sine", "amplitude": 2.0, "omega": 3.0},
    "simulation": {"t1": 0.2, "dt": 0.01, "x0": [0.3, -0.2]},
    "tuning": {"bounds": {"Kp": [1.0, 100.0], "Ki": [0.1, 20.0], "Kd": [0.1, 10.0]}},
    "robust": {"vary": {"mu": 0.1, "b": 0.1}},
}
SWARM = dict(particles=8, subswarms=2, checkpoint_every=4)


def _variant(**changes):
    """The same structure with other numbers: plant parameters, x0, bounds."""
    data = {
        **SCENARIO,
        "plant": {"name": "van_der_pol", "params": {"mu": 1.5, "b": 0.8}},
        "simulation": {**SCENARIO["simulation"], "x0": [0.1, 0.0]},
        "tuning": {"bounds": {"Kp": [2.0, 50.0], "Ki": [0.5, 10.0], "Kd": [0.2, 5.0]}},
    }
    data.update(changes)
    return sj.scenario_from_dict(data)


def test_a_second_tune_of_the_same_structure_compiles_nothing():
    first = tune(sj.scenario_from_dict(SCENARIO), seed=0, iterations=6, **SWARM)
    # Another seed, iteration count (another remainder too), bounds, parameters and x0.
    second = tune(_variant(), seed=7, iterations=11, **SWARM)
    assert second.timing["compilations"] == 0
    assert second.timing["cache_hits"] == 0  # reused in memory, not even loaded
    assert second.history != first.history


def test_a_second_robust_tune_compiles_nothing():
    robust = [
        tune(s, seed=seed, iterations=4, cost_fn=sj.robust_cost(s), **SWARM)
        for seed, s in ((0, sj.scenario_from_dict(SCENARIO)), (1, _variant()))
    ]
    assert robust[1].timing["compilations"] == 0
    # A cost jitted by the caller is still a function tune can call inside its own program.
    scenario = sj.scenario_from_dict(SCENARIO)
    jitted = tune(
        scenario, seed=0, iterations=4, cost_fn=jax.jit(sj.robust_cost(scenario)), **SWARM
    )
    assert jitted.history == robust[0].history


def test_a_second_refine_of_the_same_structure_compiles_nothing():
    first = sj.refine(sj.scenario_from_dict(SCENARIO), steps=4)
    # Other start gains, learning rate, clip norm, bounds, parameters and x0.
    start = {"Kp": 20.0, "Ki": 1.0, "Kd": 0.5}
    second = sj.refine(_variant(), start, steps=4, lr=0.02, clip_norm=0.5)
    assert second.timing["compilations"] == second.timing["cache_hits"] == 0
    assert second.history != first.history
    # A robust refinement (its grid cost a pytree too), and the surrogate of a sign law.
    for scenario in (sj.scenario_from_dict(SCENARIO), _variant()):
        robust = sj.refine(scenario, steps=3, cost_fn=sj.robust_cost(scenario))
    assert robust.timing["compilations"] == robust.timing["cache_hits"] == 0
    sliding = {
        "controller": {
            "name": "pid_smc",
            "switching": "sign",
            "gains": {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0, "k": 5.0, "ksc": 1.0},
        },
        "tuning": {"bounds": {"Kp": [1.0, 100.0], "k": [0.5, 20.0]}},
    }
    for gains in ({"Kp": 10.0}, {"Kp": 30.0, "k": 8.0}):
        sign = sj.refine(_variant(**sliding), gains, steps=3)
    assert sign.surrogate is not None
    assert sign.timing["compilations"] == sign.timing["cache_hits"] == 0


def test_another_refine_structure_compiles_again():
    """The counter can fail: another step count is another program."""
    other = sj.refine(sj.scenario_from_dict(SCENARIO), steps=2, optimizer="sgd")
    again = sj.refine(sj.scenario_from_dict(SCENARIO), steps=3, optimizer="sgd")
    assert other.timing["compilations"] + other.timing["cache_hits"] >= 1
    assert again.timing["compilations"] + again.timing["cache_hits"] >= 1


def test_another_structure_compiles_again():
    """The counter can fail: another objective is another program."""
    other = _variant(tuning={"bounds": SCENARIO["tuning"]["bounds"], "objective": "itae"})
    tune(other, seed=0, iterations=4, **SWARM)  # compiled (or already, by an earlier test)
    with compile_events() as events:
        sj.swarm_cost(other, objective="iae")(jnp.ones((3, 3)))
    assert events.compilations + events.cache_hits >= 1


def test_swarm_cost_and_simulate_reuse_their_programs():
    vectors = jnp.asarray([[10.0, 2.0, 1.0], [20.0, 1.0, 0.5]])
    sj.swarm_cost(sj.scenario_from_dict(SCENARIO))(vectors)
    system, params, x0, config = sj.build_closed_loop(_variant())
    sj.simulate(system, {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0}, params, x0, config)
    others = jnp.asarray([[30.0, 1.0, 2.0], [5.0, 4.0, 0.1]])
    with compile_events() as events:
        costs = sj.swarm_cost(_variant())(others)
        params = params._replace(mu=2.5)
        sj.simulate(system, {"Kp": 30.0, "Ki": 1.0, "Kd": 2.0}, params, (0.2, 0.1), config)
    assert events.compilations == 0
    assert np.all(np.isfinite(np.asarray(costs)))


def _tune_process(cache: str, scenario: Path, out: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["SMCJAX_CACHE_DIR"] = cache
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    command = ["tune", str(scenario), "--out", str(out), "--quiet", "--particles", "8"]
    return subprocess.run(
        [sys.executable, "-m", "smcjax", *command, "--iterations", "4", "--subswarms", "2"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def _counts(stdout: str) -> tuple[int, int]:
    match = re.search(r"\((\d+) compiled, (\d+) from the cache\)", stdout)
    assert match, stdout
    return int(match.group(1)), int(match.group(2))


@pytest.mark.slow
def test_a_second_process_loads_from_the_cache_and_a_broken_cache_is_harmless(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        "\n".join(
            [
                '[plant]\nname = "van_der_pol"',
                '[controller]\nname = "pid"\ngains = { Kp = 10.0, Ki = 2.0, Kd = 1.0 }',
                "[simulation]\nt1 = 0.2\ndt = 0.01\nx0 = [0.3, -0.2]",
                "[tuning]\nbounds = { Kp = [1.0, 100.0], Ki = [0.1, 20.0], Kd = [0.1, 10.0] }",
            ]
        )
    )
    cache = tmp_path / "cache"
    runs = [_tune_process(str(cache), scenario, tmp_path / f"G{i}.json") for i in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr
    first, second = (_counts(run.stdout) for run in runs)
    assert first[1] == 0 and first[0] >= 1
    assert second[1] >= 1  # the tune's chunk at least came from the disk
    assert (tmp_path / "G0.json").read_text().split('"timing"')[0] == (
        (tmp_path / "G1.json").read_text().split('"timing"')[0]
    )
    # Corrupted entries: a warning, compiled again, the same result.
    for entry in cache.rglob("*"):
        if entry.is_file() and not entry.name.startswith("."):
            entry.write_bytes(b"not a compiled program")
    broken = _tune_process(str(cache), scenario, tmp_path / "G2.json")
    assert broken.returncode == 0, broken.stderr
    assert (tmp_path / "G2.json").read_text().split('"timing"')[0] == (
        (tmp_path / "G0.json").read_text().split('"timing"')[0]
    )
    # A cache folder that cannot be created (below a file): a warning, no cache, same result.
    blocked = _tune_process(str(scenario / "cache"), scenario, tmp_path / "G3.json")
    assert blocked.returncode == 0, blocked.stderr
    assert "compilation cache" in blocked.stderr and "is not usable" in blocked.stderr
    assert _counts(blocked.stdout)[1] == 0


def _cache_dir_of(drop=(), **env) -> str:
    full = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", *drop)}
    full.update(env)
    full["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), full.get("PYTHONPATH", "")])
    code = "import jax, smcjax._jax_setup; print(jax.config.jax_compilation_cache_dir)"
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=full, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_cache_directory_defaults_and_opt_out(tmp_path, monkeypatch):
    # In a process: smcjax's folder is JAX's, unless the user gave JAX one.
    assert _cache_dir_of() == os.environ["SMCJAX_CACHE_DIR"]
    mine = str(tmp_path / "mine")
    assert _cache_dir_of(JAX_COMPILATION_CACHE_DIR=mine) == mine
    monkeypatch.setenv("SMCJAX_CACHE_DIR", "")
    assert cache_dir() is None
    monkeypatch.setenv("SMCJAX_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("SMCJAX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "smcjax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "smcjax"
