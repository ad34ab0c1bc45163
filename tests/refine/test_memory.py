"""Reverse-mode memory: the checkpointed scan, and refusing up front what would not fit.

Without a trace, ``rollout`` runs its steps as sqrt(N) checkpointed segments
(``smcjax._sim.simulate._scan``): the forward values are the plain scan's bit for bit, the
gradient equals the plain scan's to rounding, and XLA's memory estimate of the gradient
stops growing linearly with the horizon. Programs or robust grids whose estimate exceeds the
free memory are refused with one line naming the estimate and the alternative.
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj
from smcjax._cli.main import main
from smcjax._sim import simulate as _simulate
from smcjax._sim.build import scenario_from_dict
from smcjax._tuning import resources as _resources
from smcjax._tuning import robust as _robust
from smcjax._tuning.cost import make_cost

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = ROOT / "examples" / "pendulum_stabilisation.toml"
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"


def with_steps(path, steps, **robust):
    data = sj.load_scenario(path).to_dict()
    data["simulation"]["t1"] = steps * data["simulation"]["dt"]
    if robust:
        data["robust"] = robust
    return scenario_from_dict(data)


@pytest.mark.parametrize(
    ("path", "steps"), [(PENDULUM, 803), (VDP, 600)], ids=["sampled", "continuous"]
)
def test_checkpointed_gradient_equals_the_plain_one(monkeypatch, path, steps):
    """Segments of 29 steps (803 = 27 x 29 + 20: a tail that is not a whole segment)."""
    scenario = with_steps(path, steps)
    cost = make_cost(scenario)
    rng = np.random.default_rng(0)
    start = np.array([scenario.controller.gains[n] for n in scenario.tuning.names])
    vector = jnp.asarray(start * (1.0 + 0.05 * rng.standard_normal(start.size)))

    def evaluate():
        value, grad = jax.jit(jax.value_and_grad(cost))(vector)
        return float(value), np.asarray(grad), float(jax.jit(cost)(vector))

    monkeypatch.setattr(_simulate, "CHECKPOINT_MIN_STEPS", 16)
    v1, g1, f1 = evaluate()
    monkeypatch.setattr(_simulate, "CHECKPOINT_MIN_STEPS", 10**9)
    v0, g0, f0 = evaluate()
    assert np.all(np.isfinite(g0)) and np.any(g0 != 0)
    assert f1 == f0  # forward values unchanged, bit for bit
    assert v1 == pytest.approx(v0, rel=1e-13, abs=0)
    np.testing.assert_allclose(g1, g0, rtol=1e-12, atol=1e-12 * np.max(np.abs(g0)))


@pytest.mark.slow
def test_gradient_memory_stops_growing_with_the_horizon(monkeypatch):
    """XLA's estimate: plain grows ~linearly (x10 steps, >= x8 memory), checkpointed ~sqrt."""

    def estimate(steps):
        cost = make_cost(with_steps(PENDULUM, steps))
        vector = jnp.ones(len(sj.load_scenario(PENDULUM).tuning.names))
        return _resources.compiled_bytes(jax.jit(jax.value_and_grad(cost)).lower(vector).compile())

    small, large = 20_000, 200_000
    ckpt = (estimate(small), estimate(large))
    monkeypatch.setattr(_simulate, "CHECKPOINT_MIN_STEPS", 10**9)
    plain = (estimate(small), estimate(large))
    assert plain[1] / plain[0] > 8
    assert ckpt[1] / ckpt[0] < 5  # sqrt(10) = 3.2
    assert ckpt[1] * 20 < plain[1]


@pytest.fixture
def tiny_memory(monkeypatch):
    monkeypatch.setattr(_resources, "available_memory", lambda device=None: 1000)


def test_refine_refuses_what_would_not_fit_with_the_forward_alternative(tiny_memory):
    scenario = with_steps(VDP, 200)
    with pytest.raises(sj.ConfigError, match=r"needs about .* GiB.*--gradient forward"):
        sj.refine(scenario, steps=2)


def test_refine_cli_refusal_is_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys):
    tuned = sj.tune(with_steps(VDP, 100), particles=4, subswarms=2, iterations=1)
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps(tuned.to_json()))
    monkeypatch.setattr(_resources, "available_memory", lambda device=None: 1000)
    code = main(["refine", str(gains), "--out", str(tmp_path / "r.json"), "--steps", "2"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--gradient forward" in err and "Traceback" not in err
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("samples", [2 * 10**7, 10**20, 10**300])
def test_huge_robust_grids_are_refused_before_they_are_built(monkeypatch, samples):
    monkeypatch.setattr(_resources, "available_memory", lambda device=None: 16 * 2**30)
    scenario = with_steps(VDP, 100, vary={"mu": 0.1}, samples=samples)

    def never(robust):
        raise AssertionError("the grid was built")

    monkeypatch.setattr(_robust, "_variant_factors", never)
    with pytest.raises(sj.ConfigError, match=r"robust grid of [\d,]+ scenarios needs about"):
        _robust.robust_grid(scenario)


def test_a_robust_grid_that_fits_is_built():
    scenario = with_steps(VDP, 100, vary={"mu": 0.1}, samples=7)
    assert _robust.robust_grid(scenario).shape == (1, 7)


def test_available_memory_is_positive_and_at_most_the_physical_memory():
    import os

    available = _resources.available_memory()
    physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert isinstance(available, int) and 0 < available <= physical


def test_check_fits_names_the_estimate_and_the_alternative(monkeypatch):
    monkeypatch.setattr(_resources, "available_memory", lambda device=None: 2**30)
    _resources.check_fits(2**30, "a run", "do less")  # exactly what is free: accepted
    with pytest.raises(sj.ConfigError, match=r"^a run needs about 2 GiB, more than the 1 GiB"):
        _resources.check_fits(2**31, "a run", "do less")


@pytest.mark.parametrize("command", ["tune", "refine"])
def test_cli_refuses_a_huge_robust_grid_in_one_line(tmp_path, capsys, command):
    scenario = tmp_path / "big.toml"
    text = VDP.read_text().replace("t1 = 10.0", "t1 = 0.5")
    scenario.write_text(
        text + "\n[robust]\nvary = { mu = 0.1 }\nsamples = 10000000000000000000000\n"
    )
    if command == "tune":
        args = ["tune", str(scenario), "--robust", "--out", str(tmp_path / "g.json")]
    else:
        document = {
            "schema": "smcjax.gains/1",
            "scenario": sj.load_scenario(scenario).to_dict(),
            "gains": dict(sj.load_scenario(scenario).controller.gains),
        }
        (tmp_path / "g.json").write_text(json.dumps(document))
        args = ["refine", str(tmp_path / "g.json"), "--robust", "--out", str(tmp_path / "r.json")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "a robust grid of 10,000,000,000,000,000,000,000 scenarios needs about" in err
