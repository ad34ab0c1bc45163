"""A user's own estimator: an :class:`smcjax.estimators.AbstractEstimator` subclass in a
module beside its scenario (``[estimator] kind = "module:attribute"``), registered by
``sj.register_estimator``; bad classes refused in one line."""

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

import smcjax as sj
from smcjax._spec.registry import estimator_info

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = tomllib.loads((ROOT / "examples" / "pendulum_stabilisation.toml").read_text())

# The dirty derivative of docs/extending.md: a first-order filter w' = (y - w) / tau whose
# (y - w) / tau estimates y'.
MODULE = """
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from smcjax._spec.registry import Setting
from smcjax.estimators import AbstractEstimator, Wiring


class DirtyDerivative(AbstractEstimator):
    name: ClassVar[str] = "dirty_derivative"
    parameter_names: ClassVar[tuple[str, ...]] = ("tau",)
    order_setting: ClassVar[Setting] = Setting(1, 1, 1)

    wiring: Wiring = eqx.field(static=True)
    order: int = eqx.field(static=True, default=1)
    tau: float = eqx.field(static=True, default=0.005)

    @property
    def state_names(self):
        return tuple(f"{name}_filtered" for name in self.wiring.signals)

    def init_state(self, y0, x0):
        return jnp.asarray(y0)

    def estimate(self, state, y, parameters):
        rate = (y - state) / parameters["tau"]
        return jnp.stack([y[j] if k == 0 else rate[j] for j, k in self.wiring.fill])

    def rate(self, state, y, u, known, parameters):
        return (y - state) / parameters["tau"]

    def sample_update(self, state, y, u, known, parameters, sample_time):
        # The exact zero-order hold of the filter over the sample.
        return state + (1.0 - jnp.exp(-sample_time / parameters["tau"])) * (y - state)


class NotAnEstimator:
    name = "nothing"
"""


@pytest.fixture()
def scenario_path(tmp_path):
    (tmp_path / "my_estimators.py").write_text(MODULE)
    data = copy.deepcopy(PENDULUM)
    data["simulation"]["t1"] = 2.0
    data["sensor"] = {"measure": ["theta"], "noise": {"theta": 1e-5}}
    data["estimator"] = {"kind": "my_estimators:DirtyDerivative", "tau": 0.004}
    path = tmp_path / "scenario.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def test_a_user_estimator_beside_its_scenario_balances_the_pendulum(scenario_path):
    scenario = sj.load_scenario(scenario_path)
    assert scenario.estimator.parameters == {"tau": 0.004}
    assert scenario.estimator.fill == ((0, 0), (0, 1))
    system, params, x0, config = sj.build_closed_loop(scenario)
    sol = sj.simulate(system, dict(scenario.controller.gains), params, x0, config)
    ts, theta = np.asarray(sol.ts), np.asarray(sol.states)[:, 0]
    assert not bool(sol.diverged) and np.max(np.abs(theta[ts > 1.5])) < 0.02
    assert system.estimator.state_names == ("theta_filtered",)


def test_the_cli_runs_a_user_estimator_and_names_its_columns(scenario_path, cli):
    out = scenario_path.parent / "trace.csv"
    run = cli("simulate", scenario_path, "--out", out)
    assert run.returncode == 0, run.stderr
    assert out.read_text().splitlines()[0].endswith("I,theta_filtered")


def test_register_estimator_names_it_for_scenarios(scenario_path):
    from smcjax._spec.user_code import load_attribute

    cls = load_attribute("my_estimators:DirtyDerivative", str(scenario_path.parent))
    info = sj.register_estimator(cls)
    assert estimator_info("dirty_derivative") is info and info.order.default == 1


def test_a_class_that_is_no_estimator_is_one_line(scenario_path, cli):
    text = scenario_path.read_text().replace("DirtyDerivative", "NotAnEstimator")
    scenario_path.write_text(text)
    run = cli("check", scenario_path)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "AbstractEstimator subclass" in run.stderr
