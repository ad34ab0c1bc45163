"""The one place that knows each law's switching loop: every built-in law with a switching
term has an entry built from its validated [controller] table, the others are refused in one
line, and a new law (twisting) plugs in by name."""

import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._chattering import describing as df
from smcjax._chattering import loops
from smcjax._spec import registry
from smcjax._spec.errors import ConfigError

WITH_A_LOOP = {
    "smc": (2, 1),
    "pid_smc": (2, 1),
    "pid_smc_eq": (2, 1),
    "super_twisting": (2, 1),
    "pi_2smc": (2, 2),
    "pi_smc": (1, 1),
}
WITHOUT = sorted(set(registry.CONTROLLERS) - set(loops.LOOPS))


# The laws whose registry entry has no default gains.
GAINS = {
    "super_twisting": {"lam": 10.0, "k1": 12.0, "k2": 20.0},
    "terminal": {"beta": 2.0, "gamma": 1.5, "k": 5.0, "eps": 0.01},
}


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def example_of(name):
    """The example scenario of a law, if one names it (the laws whose gains have no
    defaults, and those that need a sampled loop, are valid there)."""
    for path in sorted(EXAMPLES.glob("*.toml")):
        if tomllib.loads(path.read_text())["controller"]["name"] == name:
            return path
    return None


def controller(name, switching="sat"):
    info = registry.CONTROLLERS[name]
    if name not in GAINS and not info.default_gains and example_of(name) is not None:
        return sj.load_scenario(example_of(name)).controller
    plant = "conical_tank" if info.relative_degrees == (1,) else "van_der_pol"
    if info.needs_subsystems:  # hierarchical_smc: a plant that declares two subsystems
        plant = "overhead_crane"
    scenario = sj.scenario_from_dict(
        {
            "plant": {"name": plant},
            "controller": {
                "name": name,
                "switching": switching,
                "gains": GAINS.get(name, dict(info.default_gains)),
            },
            "simulation": {"t1": 1.0, "dt": 0.01},
        }
    )
    return scenario.controller


@pytest.mark.parametrize("name", sorted(WITH_A_LOOP))
@pytest.mark.parametrize("switching", ["sign", "sat", "tanh"])
def test_every_switching_law_has_a_loop(name, switching):
    spec = controller(name, switching)
    loop = loops.switching_loop(spec)
    assert loop.order == WITH_A_LOOP[name][1]
    N = loop.describing(np.geomspace(1e-6, 1e2, 9), np.full(9, 100.0))
    assert np.all(np.isfinite(N)) and np.all(N.real > 0)
    assert switching in loop.describes
    scale = {"pid_smc": "Kd", "pid_smc_eq": "Kd", "pi_smc": "Kp", "pi_2smc": "Kp"}.get(name)
    assert loop.input_scale == (1.0 if scale is None else spec.gains[scale])


def test_the_super_twisting_loop_is_its_describing_function():
    spec = controller("super_twisting", "sign")
    A, omega = np.geomspace(1e-6, 1.0, 7), 265.0
    np.testing.assert_array_equal(
        loops.switching_loop(spec).describing(A, omega),
        df.super_twisting(A, omega, spec.gains["k1"], spec.gains["k2"], "sign", 0.05),
    )


def test_the_twisting_entry_is_ready_for_the_law():
    """``twisting`` (gains r1 > r2 > 0 on s = e, relative degree 2) needs no law to be
    described: its entry reads the [controller] table's gains and settings."""
    spec = SimpleNamespace(
        name="twisting", gains={"r1": 40.0, "r2": 20.0}, switching="sat", boundary=0.1, alpha=0.5
    )
    loop = loops.switching_loop(spec)
    assert loop.order == 2 and loop.input_scale == 1.0
    A, omega = np.geomspace(1e-3, 1.0, 5), 50.0
    np.testing.assert_array_equal(
        loop.describing(A, omega), df.twisting(A, omega, 40.0, 20.0, "sat", 0.1)
    )


def test_a_new_law_plugs_in_by_name():
    @loops.register_loop("test_relay")
    def build(spec):
        return loops.SwitchingLoop(
            lambda A, omega: spec.gains["eps"] * df.sign(A) + 0j, 1, 1.0, "eps sign(s)"
        )

    try:
        spec = SimpleNamespace(name="test_relay", gains={"eps": 2.0})
        assert loops.switching_loop(spec).describing(1.0, 1.0) == pytest.approx(8 / np.pi)
    finally:
        del loops.LOOPS["test_relay"]


@given(name=st.sampled_from(WITHOUT))
@settings(max_examples=10, deadline=None)
def test_a_law_without_a_switching_term_is_one_line(name):
    assert {"none", "pid", "terminal", "pi_2smc_pd"} <= set(WITHOUT)
    spec = controller(name)
    with pytest.raises(ConfigError) as info:
        loops.switching_loop(spec)
    message = str(info.value)
    assert "\n" not in message and name in message
    assert all(law in message for law in WITH_A_LOOP)
