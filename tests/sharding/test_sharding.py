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
smcjax_sharding.MIN_STEPS_PER_DEVICE = 1  # as if the batch were large
large = tune(scenario, devices="auto", **swarm)
# A robust tune by default (devices="auto", a large batch as far as auto knows) and on one.
robust_runs = [tune(scenario, cost_fn=sj.robust_cost(scenario), **swarm, **devices)
               for devices in ({}, {"devices": 1})]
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


@pytest.fixture(scope="module")
def two_devices(tmp_path_factory):
    env = {
        **os.environ,
        "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": str(ROOT / "src"),
    }
    done = subprocess.run(
        [sys.executable, "-c", TWO_DEVICES, json.dumps(SCENARIO), str(VDP)],
        cwd=tmp_path_factory.mktemp("sharding"),
        capture_output=True,
        text=True,
        env=env,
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


def test_the_default_robust_tune_is_the_one_device_one(two_devices):
    """A robust tune with the default devices ("auto") stays on one device even where the
    work would pay for two: the same gains and history bit for bit as ``devices=1``."""
    default, one = two_devices["robust"]
    assert default[2] == one[2] == 1
    assert default == one


@pytest.mark.parametrize(
    ("size", "steps", "devices", "expected"),
    [
        (50, 1000, 16, 1),  # 50 particles x 1000 steps: too little for even two devices
        (256, 1000, 2, 1),
        (1000, 1000, 2, 1),  # 1 M steps: not reliably faster on 2 (sharding.md)
        (2000, 1000, 2, 2),
        (10_000, 1000, 16, 10),  # 1 M steps per device at least
        (10_000, 1000, 3, 2),  # 3 does not divide 10,000
        (64, 16 * 10_000, 16, 8),  # a grid of 16 x 10,000 steps per particle
        (7, 10**9, 4, 1),
    ],
)
def test_auto_devices_rule(monkeypatch, size, steps, devices, expected):
    monkeypatch.setattr(smcjax_sharding.jax, "device_count", lambda: devices)
    assert smcjax_sharding.auto_devices(size, steps) == expected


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
