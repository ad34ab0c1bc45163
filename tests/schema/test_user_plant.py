"""A user's own plant: ``ControlAffine`` in a module beside its scenario (examples/dc_motor.py).

It simulates, tunes and refines from the command line; its trace matches an independent
derivation of the same closed loop (SciPy's solve_ivp of the hand-written SMC law); bad
modules and plants are refused in one line naming ``module:attribute``, and an exception in
the user's own code is shown with the user's frames only.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import smcjax as sj
from smcjax._spec.registry import load_attribute, plant_info

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "dc_motor_user_plant.toml"


@pytest.fixture()
def folder(tmp_path):
    """The example's scenario and module, copied to a folder of their own."""
    for name in ("dc_motor_user_plant.toml", "dc_motor.py"):
        shutil.copy(ROOT / "examples" / name, tmp_path / name)
    return tmp_path


@pytest.mark.slow
def test_the_user_plant_simulates_tunes_and_refines_from_the_cli(folder, cli):
    """Run from another folder, so the module is found beside the scenario, not on the path."""
    elsewhere = folder / "run"
    elsewhere.mkdir()
    scenario = folder / "dc_motor_user_plant.toml"
    done = cli("simulate", scenario, "--out", "trace.csv", "--json", cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    with open(elsewhere / "trace.csv") as handle:
        assert next(csv.reader(handle))[:3] == ["t", "theta", "omega"]
    assert json.loads(done.stdout)["diverged"] is False

    gains = folder / "GAINS.json"
    done = cli(
        "tune", scenario, "--particles", 4, "--subswarms", 1, "--iterations", 2,
        "--out", gains, "--quiet", cwd=elsewhere,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    document = json.loads(gains.read_text())
    assert document["scenario"]["plant"]["name"] == "dc_motor:plant"
    assert set(document["gains"]) == {"lam", "k", "eps"}

    done = cli("refine", gains, "--steps", 2, "--out", folder / "REFINED.json", cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    refined = json.loads((folder / "REFINED.json").read_text())
    assert refined["refinement"]["final_cost"] <= refined["refinement"]["start_cost"]


@pytest.mark.slow
def test_gains_saved_anywhere_refine_with_the_plant_beside_the_tuned_scenario(
    folder, tmp_path, cli
):
    """A GAINS.json names the scenario file it was tuned from; refine finds the user's module
    there wherever the gains file is, then beside the gains file, else says where it looked."""
    outputs = tmp_path / "outputs"
    outputs.mkdir()
    gains = outputs / "GAINS.json"
    done = cli(
        "tune", folder / "dc_motor_user_plant.toml", "--particles", 4, "--subswarms", 1,
        "--iterations", 2, "--out", gains, "--quiet", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    document = json.loads(gains.read_text())
    assert Path(document["scenario_file"]) == (folder / "dc_motor_user_plant.toml").resolve()
    done = cli("refine", gains, "--steps", 1, "--out", outputs / "R1.json", cwd=outputs)
    assert done.returncode == 0, done.stderr

    # The tuned scenario's folder gone: the module beside the gains file serves.
    moved = tmp_path / "moved"
    moved.mkdir()
    shutil.move(str(folder / "dc_motor.py"), moved / "dc_motor.py")
    shutil.copy(gains, moved / "GAINS.json")
    done = cli("refine", moved / "GAINS.json", "--steps", 1, "--out", moved / "R.json",
                  cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr

    # Neither: one line, exit 2.
    done = cli("refine", gains, "--steps", 1, "--out", outputs / "R2.json", cwd=tmp_path)
    assert done.returncode == 2
    assert "'dc_motor' not found beside the scenario" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def tuned_document():
    return sj.tune(
        sj.load_scenario(EXAMPLE), particles=4, subswarms=1, iterations=1, seed=0
    ).to_json()


@pytest.mark.parametrize("recorded", [3, ["a"], {"b": 1}, True])
def test_a_scenario_file_that_is_not_a_path_is_refused_in_one_line(recorded, tuned_document):
    from smcjax._spec.schema import scenario_from_gains_document

    document = {**tuned_document, "scenario_file": recorded}
    with pytest.raises(sj.ConfigError, match="'scenario_file' must be a path"):
        scenario_from_gains_document(document, "GAINS.json")


def test_the_trace_matches_an_independent_derivation():
    """The SMC law s = e' + lam e, s' = -eps tanh(s/phi) - k s written out by hand on the
    motor's F and G, integrated by solve_ivp at tight tolerances: the rk4 trace (dt = 1 ms)
    agrees to 1e-7 rad."""
    scenario = sj.load_scenario(EXAMPLE)
    system, params, x0, config = sj.build_closed_loop(scenario)
    solution = sj.simulate(system, scenario.controller.gains, params, x0, config)
    g = scenario.controller.gains
    phi = scenario.controller.boundary
    d = scenario.disturbance.fields["value"]
    p = params
    r = scenario.reference.fields["value"]

    def closed_loop(t, x):
        theta, omega = x
        F = -(p.b / p.J + p.K**2 / (p.J * p.R)) * omega - p.mgl / p.J * np.sin(theta)
        G = p.K / (p.J * p.R)
        e, de = r - theta, -omega
        s = de + g["lam"] * e
        u = (g["lam"] * de + g["k"] * s + g["eps"] * np.tanh(s / phi) - F) / G
        return [omega, F + G * u + d]

    t = np.asarray(solution.ts)
    reference = solve_ivp(closed_loop, (0.0, t[-1]), x0, t_eval=t, rtol=1e-12, atol=1e-12)
    theta = np.asarray(solution.states)[:, 0]
    np.testing.assert_allclose(theta, reference.y[0], rtol=0, atol=1e-7)
    assert abs(theta[-1] - r) < 0.05, "the arm reaches the set-point (the test is not vacuous)"


BAD_MODULES = {
    "no such module": ("nowhere_at_all:plant", "", "module 'nowhere_at_all' not found"),
    "no such attribute": ("mod:missing", "x = 1\n", "has no attribute 'missing'"),
    "wrong type": ("mod:x", "x = 1\n", "not an smcjax.plants.AbstractPlant"),
    "vector terms": (
        "mod:plant",
        "import jax.numpy as jnp\nimport smcjax as sj\nfrom typing import NamedTuple\n"
        "class P(NamedTuple):\n    a: float = 1.0\n"
        "plant = sj.plants.ControlAffine(lambda x, p: (x, x), name='v', states=('y', 'dy'),"
        " params=P(), x0=(0.0, 0.0))\n",
        "F has shape (2,)",
    ),
    "not finite at x0": (
        "mod:plant",
        "import jax.numpy as jnp\nimport smcjax as sj\nfrom typing import NamedTuple\n"
        "class P(NamedTuple):\n    a: float = 0.0\n"
        "plant = sj.plants.ControlAffine(lambda x, p: (jnp.asarray(1.0) / p.a, 1.0), name='v',"
        " states=('y',), params=P(), x0=(0.0,))\n",
        "gives F = inf, not finite",
    ),
    "float() of the state": (
        "mod:plant",
        "import smcjax as sj\nfrom typing import NamedTuple\n"
        "class P(NamedTuple):\n    a: float = 1.0\n"
        "def terms(x, p):\n    return -p.a * float(x[0]), 1.0\n"
        "plant = sj.plants.ControlAffine(terms, name='v', states=('y',), params=P(), x0=(0.5,))\n",
        "cannot be traced by JAX: in terms (mod.py:6) `return -p.a * float(x[0]), 1.0`",
    ),
    "a Python if on the state": (
        "mod:plant",
        "import smcjax as sj\nfrom typing import NamedTuple\n"
        "class P(NamedTuple):\n    a: float = 1.0\n"
        "def terms(x, p):\n    if x[0] > 0:\n        return -p.a * x[0], 1.0\n"
        "    return p.a * x[0], 1.0\n"
        "plant = sj.plants.ControlAffine(terms, name='v', states=('y',), params=P(), x0=(0.5,))\n",
        "as a Python bool (an if, and, or, not); write it with jax.numpy array operations: "
        "jnp.where(condition, a, b)",
    ),
    "sys.exit(0) at import": ("mod:plant", "import sys\nsys.exit(0)\n", "called sys.exit(0)"),
    "sys.exit(5) at import": ("mod:plant", "import sys\nsys.exit(5)\n", "called sys.exit(5)"),
}


@pytest.mark.parametrize("case", sorted(BAD_MODULES))
def test_bad_user_plants_are_one_line_naming_module_attribute(case, tmp_path):
    name, source, fragment = BAD_MODULES[case]
    if source:
        (tmp_path / "mod.py").write_text(source)
    with pytest.raises(sj.ConfigError) as caught:
        plant_info(name, base=tmp_path)
    message = str(caught.value)
    assert "\n" not in message and fragment in message and name.split(":")[0] in message


def test_an_exception_in_the_users_code_shows_the_users_frames(tmp_path):
    (tmp_path / "broken.py").write_text("def helper():\n    return 1 / 0\n\nvalue = helper()\n")
    with pytest.raises(sj.ConfigError) as caught:
        load_attribute("broken:value", tmp_path)
    message = str(caught.value)
    first, *frames = message.splitlines()
    assert first == "broken:value: ZeroDivisionError: division by zero"
    assert any("broken.py" in line and "helper" in line for line in frames)
    assert not any("smcjax" in line or "importlib" in line for line in frames)


def test_a_bad_user_plant_through_the_cli_exits_2_without_a_traceback(folder, cli):
    scenario = folder / "dc_motor_user_plant.toml"
    scenario.write_text(scenario.read_text().replace("dc_motor:plant", "dc_motor:plnt"))
    done = cli("simulate", scenario, "--out", "o.csv", cwd=folder)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smcjax: error: 'dc_motor:plnt'")
    assert "has no attribute 'plnt'" in lines[0] and "Traceback" not in done.stderr
    assert not (folder / "o.csv").exists()


def test_a_user_module_that_exits_is_refused_by_the_cli_in_one_line(folder, cli):
    """``sys.exit(5)`` in the user's module is the user's bug, not the command's status."""
    (folder / "dc_motor.py").write_text("import sys\nsys.exit(5)\n")
    done = cli("simulate", folder / "dc_motor_user_plant.toml", "--out", "o.csv", cwd=folder)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "dc_motor:plant: called sys.exit(5)" in lines[0]
    assert not (folder / "o.csv").exists()


LAW_WITH_A_PYTHON_IF = """\
import equinox as eqx
from smcjax.control import AbstractController, error_signals


class Law(AbstractController):
    name = "branchy"
    gain_names = ("lam",)
    positive_gains = ("lam",)
    relative_degrees = (2,)
    default_gains = {"lam": 1.0}
    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, integral, gains):
        return sig.de + gains["lam"] * sig.e

    def control(self, t, x, integral, gains, plant, params, reference):
        s = self.surface(error_signals(t, x, plant, params, reference), integral, gains)
        if s > 0:
            return plant.invert(x, -1.0, params), s
        return plant.invert(x, 1.0, params), s
"""


def test_a_user_law_jax_cannot_trace_is_one_line_from_the_cli(tmp_path, capsys):
    """The law is traced inside the rollout: the command names its line and the fix."""
    from smcjax._cli.main import main

    (tmp_path / "mylaw.py").write_text(LAW_WITH_A_PYTHON_IF)
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        '[plant]\nname = "van_der_pol"\n[controller]\nname = "mylaw:Law"\n'
        "gains = { lam = 2.0 }\n[simulation]\nt1 = 0.1\ndt = 0.01\n"
    )
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "o.csv")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "cannot be traced by JAX: in control (mylaw.py:20) `if s > 0:`" in line
    assert "jnp.where(condition, a, b)" in line and not (tmp_path / "o.csv").exists()


def test_input_bounds_clip_the_law_and_are_checked():
    """``input_bounds`` is the physical range of u: a one-sided one clips the law's input."""

    class P(NamedTuple):
        a: float = 1.0

    def terms(x, p):
        return -p.a * x[0], 1.0

    kwargs = dict(name="one_sided", states=("y",), params=P(), x0=(1.0,))
    bounded = sj.plants.ControlAffine(terms, input_bounds=(0.0, float("inf")), **kwargs)
    lo, hi = bounded.input_bounds(P())
    assert (float(lo), float(hi)) == (0.0, float("inf"))
    by_params = sj.plants.ControlAffine(terms, input_bounds=lambda p: (-p.a, 2 * p.a), **kwargs)
    assert [float(v) for v in by_params.input_bounds(P(a=3.0))] == [-3.0, 6.0]
    for bad in [(1.0, 0.0), (0.0, float("nan")), "ab", (1.0,)]:
        with pytest.raises(sj.ConfigError, match="input_bounds"):
            sj.plants.ControlAffine(terms, input_bounds=bad, **kwargs)
    # Tracking y_d = 0 from y = 1 asks for u < 0: the plant limited to u >= 0 holds u on its
    # bound 0, where the same plant unbounded goes negative.
    gains = {"Kp": 5.0, "Ki": 1.0, "k": 2.0, "ksc": 0.1}
    lowest = {}
    for plant in (bounded, sj.plants.ControlAffine(terms, **{**kwargs, "name": "two_sided"})):
        sj.register_plant(plant)
        data = {
            "plant": {"name": plant.name},
            "controller": {"name": "pi_smc", "gains": gains},
            "simulation": {"t1": 1.0, "dt": 0.01},
        }
        system, params, x0, config = sj.build_closed_loop(sj.scenario_from_dict(data))
        lowest[plant.name] = float(np.min(sj.simulate(system, gains, params, x0, config).u))
    assert lowest["one_sided"] == 0.0 and lowest["two_sided"] < -0.1


def test_register_plant_makes_a_name_available():
    module = load_attribute("dc_motor:plant", ROOT / "examples")
    info = sj.register_plant(module)
    assert info.name == "my_dc_motor" and info.states == ("theta", "omega")
    data = sj.load_scenario(EXAMPLE).to_dict()
    data["plant"]["name"] = "my_dc_motor"
    scenario = sj.scenario_from_dict(data)
    assert scenario.plant.info is info
    assert scenario.plant.parameters(scale={"J": 2.0}).J == pytest.approx(0.02)


USER_CONTROLLER = '''
import equinox as eqx
from smcjax.control import AbstractController, error_signals


class PD(AbstractController):
    """u = (Kp e + Kd e') / G-free: a plain PD on the output, a user's own law."""

    name = "user_pd"
    gain_names = ("Kp", "Kd")
    positive_gains = ("Kp",)
    relative_degrees = (2,)
    default_gains = {"Kp": 20.0, "Kd": 2.0}
    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, integral, gains):
        return gains["Kp"] * sig.e + gains["Kd"] * sig.de

    def control(self, t, x, integral, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        s = self.surface(sig, integral, gains)
        return s, s
'''


def test_a_user_controller_on_a_user_plant_over_a_robust_grid(folder):
    """``[controller] name = "module:attribute"`` and ``[robust] vary`` over the user plant's
    own parameters: the grid's costs are finite and differ between the corners."""
    (folder / "user_law.py").write_text(USER_CONTROLLER)
    data = sj.load_scenario(folder / "dc_motor_user_plant.toml").to_dict()
    data["controller"] = {"name": "user_law:PD", "gains": {"Kp": 20.0, "Kd": 2.0}}
    data["simulation"].update(t1=0.5, dt=0.005)
    data["tuning"] = {"bounds": {"Kp": [1.0, 100.0]}}
    data["robust"] = {"vary": {"J": 0.3}}
    scenario = sj.scenario_from_dict(data, source=str(folder / "dc_motor_user_plant.toml"))
    assert scenario.controller.info.gain_names == ("Kp", "Kd")
    report = sj.robust_report(scenario, scenario.controller.gains)
    costs = [entry["cost"] for entry in report["scenarios"]]
    assert len(costs) == 2 and all(np.isfinite(costs)) and costs[0] != costs[1]
    assert [entry["params"]["J"] for entry in report["scenarios"]] == pytest.approx([0.007, 0.013])


def test_an_installed_package_registers_through_the_entry_point_group(monkeypatch):
    from importlib.metadata import EntryPoint

    import smcjax._spec.registry as registry

    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    entry = EntryPoint(name="packaged_motor", value="dc_motor:plant", group="smcjax.plants")
    monkeypatch.setattr(
        registry.importlib.metadata,
        "entry_points",
        lambda group, name: [entry] if (group, name) == (entry.group, entry.name) else [],
    )
    monkeypatch.setattr(registry, "_USER", {"plant": {}, "controller": {}})
    info = plant_info("packaged_motor")
    assert info.name == "packaged_motor" and info.states == ("theta", "omega")
    assert info.default_params().J == 0.01


class _Pendulum(NamedTuple):
    a: float = 1.0


def _loop(plant, controller: dict, reference: float, t1: float):
    sj.register_plant(plant)
    data = {
        "plant": {"name": plant.name},
        "controller": controller,
        "reference": {"kind": "constant", "value": reference},
        "simulation": {"t1": t1, "dt": 0.01},
    }
    scenario = sj.scenario_from_dict(data)
    system, params, x0, config = sj.build_closed_loop(scenario)
    return sj.simulate(system, scenario.controller.gains, params, x0, config)


def test_a_user_plants_singularity_is_regularised_and_counted():
    """G = cos(y) vanishes at y = pi/2, which the swing from 0 to 2 rad crosses: with g_min the
    law stays bounded and the metrics count the near-singular steps."""
    plant = sj.plants.ControlAffine(
        lambda x, p: (-p.a * x[1], jnp.cos(x[0])),
        name="cos_gain",
        states=("y", "dy"),
        params=_Pendulum(),
        x0=(0.0, 0.0),
        g_min=0.2,
    )
    smc = {"name": "smc", "gains": {"lam": 2.0, "k": 2.0, "eps": 0.5}, "u_limit": 50.0}
    metrics = _loop(plant, smc, 2.0, 6.0).metrics
    assert int(metrics["near_singular_steps"]) > 0
    assert float(metrics["min_abs_g"]) < 0.2
    assert float(metrics["max_abs_u"]) <= 50.0 and not bool(metrics["diverged"])


def test_a_user_plant_that_blows_up_is_reported_as_divergent():
    """y'' = y^3 from y = 1 without control escapes in finite time: data, not a crash."""
    plant = sj.plants.ControlAffine(
        lambda x, p: (p.a * x[0] ** 3, 1.0),
        name="cubic",
        states=("y", "dy"),
        params=_Pendulum(),
        x0=(1.0, 0.0),
    )
    metrics = _loop(plant, {"name": "none"}, 0.0, 5.0).metrics
    assert bool(metrics["diverged"]) and 0.0 < float(metrics["divergence_time"]) < 5.0


SUBCLASS = '''
from typing import NamedTuple

import jax.numpy as jnp
from smcjax.plants import AbstractPlant


class LagParams(NamedTuple):
    tau: float = 0.5


class Lag(AbstractPlant):
    """y' = (-y + u) / tau: a first-order lag written against the AbstractPlant contract."""

    name = "lag"
    state_names = ("y",)
    relative_degree = 1
    input_sign = 1.0

    def default_params(self):
        return LagParams()

    def default_x0(self):
        return (0.0,)

    def dynamics(self, t, x, u, params, d=0.0):
        F, G = self.affine_terms(x, params)
        return jnp.stack([F + G * u + d])

    def output(self, x, params):
        return x[0]

    def affine_terms(self, x, params):
        return -x[0] / params.tau, 1.0 / params.tau + 0.0 * x[0]

    def gain_floor(self, params):
        return jnp.asarray(0.0)
'''


def test_an_abstract_plant_subclass_is_a_plant_too(tmp_path):
    """The attribute may be an AbstractPlant subclass (instantiated without arguments); its
    parameters are checked and overridden like a built-in's."""
    (tmp_path / "lag.py").write_text(SUBCLASS)
    info = plant_info("lag:Lag", base=tmp_path)
    assert (info.states, info.relative_degree, info.default_params().tau) == (("y",), 1, 0.5)
    data = {
        "plant": {"name": "lag:Lag", "params": {"tau": 0.25}},
        "controller": {"name": "pi_smc", "gains": {"Kp": 1.0, "Ki": 1.0, "k": 1.0, "ksc": 0.1}},
        "simulation": {"t1": 1.0, "dt": 0.01},
    }
    scenario = sj.scenario_from_dict(data, source=str(tmp_path / "s.toml"))
    assert scenario.plant.parameters().tau == 0.25
    data["plant"]["params"] = {"tao": 0.25}
    with pytest.raises(sj.ConfigError, match="unknown lag:Lag parameter 'tao'.*valid: tau"):
        sj.scenario_from_dict(data, source=str(tmp_path / "s.toml"))
