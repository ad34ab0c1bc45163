"""Sharding over devices: the same results on two forced CPU devices as on one.

JAX fixes its device count when it starts, so the two-device runs happen in a subprocess
started with ``XLA_FLAGS=--xla_force_host_platform_device_count=2``. It tunes a short Van der
Pol scenario on one and on two devices, evaluates a robust grid both ways, and tries the
refusals; this process compares what it prints.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import smcjax as sj
import smcjax._tuning.sharding as smcjax_sharding
from smcjax._cli.main import main
from smcjax._tuning.tune import tune

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
TANK = ROOT / "examples" / "conical_tank_leak.toml"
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
TWO_DEVICES = """
import contextlib, io, json, sys
import jax, jax.numpy as jnp, numpy as np
import smcjax as sj
import smcjax._tuning.sharding as smcjax_sharding
from smcjax._cli.main import main
from smcjax._tuning.robust import grid_costs
from smcjax._tuning.tune import tune

scenario = sj.scenario_from_dict(json.loads(sys.argv[1]))
swarm = dict(particles=8, subswarms=2, iterations=3, checkpoint_every=3, seed=5)
one, two = (tune(scenario, devices=n, **swarm) for n in (1, 2))
small = tune(scenario, devices="auto", **swarm)  # too little work: stays on one device
# A robust tune of 8 particles x 4 corners by default (devices="auto": 16 rollouts a device
# would be too few) and on one device.
robust_runs = [tune(scenario, cost_fn=sj.robust_cost(scenario), **swarm, **devices)
               for devices in ({}, {"devices": 1})]
smcjax_sharding.MIN_STEPS_PER_DEVICE = 1  # as if the batch were large
large = tune(scenario, devices="auto", **swarm)
robust = sj.robust_cost(scenario, devices="auto")
vector = jnp.asarray([scenario.controller.gains[n] for n in scenario.tuning.names])
grids = [np.asarray(jax.jit(grid_costs(scenario, devices=n))(vector)).tolist() for n in (1, 2)]
errors = []
for devices in (2, 3):
    try:
        tune(scenario, devices=devices, particles=9, subswarms=3, iterations=1)
    except sj.ConfigError as err:
        errors.append(str(err))
stderr = io.StringIO()
with contextlib.redirect_stderr(stderr):
    status = main(["tune", sys.argv[2], "--devices", "4", "--out", "G.json"])
print(json.dumps({
    "devices": jax.device_count(),
    "gains": [one.gains, two.gains, large.gains],
    "history": [one.history, two.history, large.history],
    "auto": [small.timing["devices"], large.timing["devices"], robust.costs.devices],
    "small": [small.gains, small.history],
    "robust": [[r.gains, r.history, r.timing["devices"]] for r in robust_runs],
    "grids": grids,
    "errors": errors,
    "cli": [status, stderr.getvalue()],
}))
"""


# Two robust grids, each shortened (100 and 200 steps) and tuned by 16 particles: Van der
# Pol's 8 corners x 2 sine disturbances (the benchmark's grid, whose costs a plain two-device
# program computes to other last bits: 3 of these 16 particles' costs) and the leaking tank's
# 3 parameters x 2 disturbance kinds.
ROBUST_GRIDS = """
import json, sys
import jax, numpy as np
import smcjax as sj
from smcjax._tuning.sharding import compiler_options, shard_batch
from smcjax._tuning.tune import search_bounds, tune

def shortened(path, steps, robust):
    data = sj.load_scenario(path).to_dict()
    data["simulation"]["t1"] = steps * data["simulation"]["dt"]
    return sj.scenario_from_dict({**data, "robust": robust})

vdp = shortened(sys.argv[1], 100, {"vary": {"mu": 0.1, "b": 0.1, "a": 0.1}, "disturbances": [
    {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    {"kind": "sine", "amplitude": 12.0, "omega": 1.5}]})
tank = shortened(sys.argv[2], 200, {"vary": {"R": 0.1, "discharge": 0.1, "leak": 0.2},
    "disturbances": [{"kind": "none"}, {"kind": "sine", "amplitude": 0.05, "omega": 0.1}]})
cost = sj.robust_cost(vdp)
names, bounds = search_bounds(vdp)
unit = jax.random.uniform(jax.random.PRNGKey(0), (16, len(names)))
vectors = bounds.lower + unit * (bounds.upper - bounds.lower)
sharded = jax.jit(shard_batch(jax.vmap(cost), 2, 16)).lower(vectors).compile(compiler_options(2))
out = {"vdp_costs": [np.asarray(jax.jit(jax.vmap(cost))(vectors)).tolist(),
                     np.asarray(sharded(vectors)).tolist()]}
swarm = dict(particles=16, subswarms=2, iterations=3, checkpoint_every=2, seed=3)
for name, scenario in (("vdp", vdp), ("tank", tank)):
    runs = [tune(scenario, cost_fn=sj.robust_cost(scenario), **swarm, **devices)
            for devices in ({}, {"devices": 1})]
    out[name] = [{"devices": r.timing["devices"], "gains": r.gains, "cost": r.cost,
                  "history": r.history} for r in runs]
print(json.dumps(out))
"""


def two_device_env() -> dict:
    return {
        **os.environ,
        "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": str(ROOT / "src"),
    }


@pytest.fixture(scope="module")
def two_devices(tmp_path_factory):
    done = subprocess.run(
        [sys.executable, "-c", TWO_DEVICES, json.dumps(SCENARIO), str(VDP)],
        cwd=tmp_path_factory.mktemp("sharding"),
        capture_output=True,
        text=True,
        env=two_device_env(),
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_two_devices_tune_to_the_single_device_gains(two_devices):
    """Bit for bit on the machines tried; the test allows the last bits (1e-12) that a
    different vectorisation of the per-device batch could change."""
    assert two_devices["devices"] == 2
    one, *sharded = two_devices["gains"]
    for gains in sharded:
        assert one.keys() == gains.keys()
        for name in one:
            assert gains[name] == pytest.approx(one[name], rel=1e-12, abs=0.0), name
    reference, *histories = two_devices["history"]
    for history in histories:
        np.testing.assert_allclose(history, reference, rtol=1e-12, atol=0.0)


def test_auto_devices_choose_by_the_work(two_devices):
    """``devices="auto"``: one device for a small batch (the very same run as devices=1),
    both for a large one (its result is compared above), the robust grid's 4 variants too."""
    assert two_devices["auto"] == [1, 2, 2]
    one_gains, one_history = two_devices["gains"][0], two_devices["history"][0]
    assert two_devices["small"] == [one_gains, one_history]


def test_a_small_default_robust_tune_is_the_one_device_one(two_devices):
    """A robust tune too small for two devices (16 rollouts a device) stays on one by
    default: the very run of ``devices=1``. (Sharded, blocks this small were seen to round
    a cost to another last bit; auto shards from 128 rollouts a device, tested below.)"""
    default, one = two_devices["robust"]
    assert default[2] == one[2] == 1
    assert default == one


@pytest.fixture(scope="module")
def robust_grids(tmp_path_factory):
    done = subprocess.run(
        [sys.executable, "-c", ROBUST_GRIDS, str(VDP), str(TANK)],
        cwd=tmp_path_factory.mktemp("robust-grids"),
        capture_output=True,
        text=True,
        env=two_device_env(),
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_sharded_van_der_pol_grid_costs_the_one_device_costs(robust_grids):
    """The grid whose two-device program rounded some divisions differently (docs/scaling.md,
    "Same result"): every particle's aggregate bit for bit, in the program ``tune`` compiles
    for two devices (smcjax._tuning.sharding.SHARDED_COMPILER_OPTIONS)."""
    one, two = robust_grids["vdp_costs"]
    assert len(one) == 16
    assert two == one


@pytest.mark.parametrize("grid", ["vdp", "tank"])
def test_default_robust_tunes_shard_to_the_one_device_result(robust_grids, grid):
    """``devices="auto"`` puts a robust tune of 16 particles x 16 scenarios on both devices,
    with the gains, cost and history of ``devices=1`` bit for bit."""
    auto, one = robust_grids[grid]
    assert (auto["devices"], one["devices"]) == (2, 1)
    assert (auto["gains"], auto["cost"], auto["history"]) == (
        one["gains"],
        one["cost"],
        one["history"],
    )


@pytest.mark.parametrize(
    ("size", "steps", "devices", "expected"),
    [
        (50, 1000, 16, 1),  # 50 particles x 1000 steps: too little for even two devices
        (254, 1000, 2, 1),  # 127 rollouts a device
        (256, 1000, 2, 2),  # 128 rollouts a device
        (1000, 1000, 2, 2),
        (10_000, 1000, 16, 16),  # 625 rollouts a device
        (2_000, 1000, 16, 10),  # 125 rollouts on 16 devices, too few; 200 on 10
        (10_000, 1000, 3, 2),  # 3 does not divide 10,000
        (64, 16 * 10_000, 16, 8),  # a grid of 16 x 10,000 steps per particle
        (7, 10**9, 4, 1),
    ],
)
def test_auto_devices_rule(monkeypatch, size, steps, devices, expected):
    monkeypatch.setattr(smcjax_sharding.jax, "device_count", lambda: devices)
    assert smcjax_sharding.auto_devices(size, steps) == expected


@pytest.mark.parametrize(
    ("size", "rollouts", "devices", "expected"),
    [
        (64, 16, 2, 2),  # the robust tank tune: 512 rollouts a device
        (16, 16, 2, 2),  # 128 a device
        (16, 4, 2, 1),
        (64, 16, 16, 8),  # 128 rollouts a device on 8
    ],
)
def test_auto_devices_count_a_grid_s_rollouts(monkeypatch, size, rollouts, devices, expected):
    monkeypatch.setattr(smcjax_sharding.jax, "device_count", lambda: devices)
    assert smcjax_sharding.auto_devices(size, rollouts * 100, rollouts) == expected


def test_one_device_compiles_with_xla_s_defaults():
    """Only a program over several devices gets the sharded options: the one-device program
    (``--devices 1``, every recorded cost) is compiled as before."""
    assert smcjax_sharding.compiler_options(1) is None
    assert smcjax_sharding.compiler_options(2) == smcjax_sharding.SHARDED_COMPILER_OPTIONS


def test_a_sharded_robust_grid_equals_the_single_device_one(two_devices):
    one, two = two_devices["grids"]
    assert np.shape(one) == (1, 4)
    np.testing.assert_allclose(two, one, rtol=1e-12, atol=0.0)


def test_refusals(two_devices):
    indivisible, too_many = two_devices["errors"]
    assert indivisible == "9 particles do not divide over 2 devices; use a multiple of 2"
    assert too_many.startswith("--devices 3 asks for more devices than the 2 cpu devices")
    status, stderr = two_devices["cli"]
    assert status == 2 and stderr.count("\n") == 1
    assert stderr.startswith("smcjax: error: --devices 4 asks for more devices than the 2")


def test_more_devices_than_jax_sees_are_refused(tmp_path, capsys):
    scenario = sj.load_scenario(VDP)
    many = jax.device_count() + 1
    with pytest.raises(sj.ConfigError, match="XLA_FLAGS=--xla_force_host_platform_device_count"):
        tune(scenario, devices=many, particles=4 * many, subswarms=2, iterations=1)
    out = str(tmp_path / "G.json")
    assert main(["tune", str(VDP), "--devices", str(many), "--out", out]) == 2
    assert capsys.readouterr().err.startswith(f"smcjax: error: --devices {many} asks for more")


@given(st.one_of(st.text(max_size=5), st.integers(max_value=0), st.floats(), st.booleans()))
def test_bad_device_counts_are_refused_in_one_line(value):
    assume(value != "auto" and not (isinstance(value, str) and value.strip().isdigit()))
    with pytest.raises(sj.ConfigError, match="devices must be 'auto' or a positive whole number"):
        smcjax_sharding.parse_devices(value)


@pytest.mark.parametrize(("value", "expected"), [("auto", "auto"), ("3", 3), (" 2 ", 2), (4, 4)])
def test_good_device_counts(value, expected):
    assert smcjax_sharding.parse_devices(value) == expected
