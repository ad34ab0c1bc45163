"""The JAX-free schema and registry: one source for every name and rule, no import circle."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from smcjax import ConfigError
from smcjax._spec.registry import CONTROLLERS, PLANTS
from smcjax._spec.schema import SOLVERS, SWITCHING_NAMES, load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
TANK = {
    "plant": {"name": "conical_tank", "params": {"F_in_max": 416.667, "leak": 15.0}},
    "controller": {"name": "pi_smc", "gains": {"Kp": 105.0, "Ki": 4.2, "k": 20.0, "ksc": 1.5}},
    "reference": {"kind": "constant", "value": 30.0},
    "simulation": {"t1": 10.0, "dt": 0.02},
}


def test_the_schema_reads_every_example_without_jax():
    """Validating a scenario of a built-in plant, a robust table and a gains document imports
    neither JAX nor equinox nor the models, nor the robust-tuning module (no circle through
    it). (A user's plant is a JAX object: loading it imports JAX.)"""
    code = (
        "import sys, pathlib\n"
        "from smcjax._spec.schema import (load_scenario, gains_document,\n"
        "    scenario_from_gains_document)\n"
        f"for path in sorted(pathlib.Path({str(ROOT / 'examples')!r}).glob('*.toml')):\n"
        "    if path.stem == 'dc_motor_user_plant': continue\n"
        "    s = load_scenario(path)\n"
        "    scenario_from_gains_document(gains_document(s, s.controller.gains), 'G.json')\n"
        "heavy = [m for m in ('jax', 'equinox', 'diffrax', 'smcjax.plants', 'smcjax.control',\n"
        "         'smcjax._tuning.robust', 'smcjax._sim.build', 'numpy') if m in sys.modules]\n"
        "print(heavy)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(ROOT / "src")},
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_the_classes_take_their_metadata_from_the_registry():
    """Each built-in class states what its registry entry states (one source, read twice)."""
    for name, info in PLANTS.items():
        plant = info.build(**info.options)
        assert (plant.name, plant.state_names, plant.relative_degree) == (
            name,
            info.states,
            info.relative_degree,
        )
        assert plant.default_params() == info.params() and plant.default_x0() == info.x0
    for name, info in CONTROLLERS.items():
        cls = info.build().__class__
        assert (cls.name, cls.gain_names, cls.positive_gains) == (
            name,
            info.gain_names,
            info.positive_gains,
        )
        assert cls.relative_degrees == info.relative_degrees
        assert cls.default_gains == dict(info.default_gains)
        assert set(cls.default_gains) <= set(cls.gain_names)


def test_the_schema_names_match_the_implementations():
    """Every solver name the schema accepts is implemented: written out (fused), a diffrax
    solver, or the adaptive reference; every switching name is a function."""
    from smcjax._sim.solvers import FUSED_SOLVERS, diffrax_solver
    from smcjax.sliding import SWITCHING_FUNCTIONS

    for name in SOLVERS:
        assert name == "adaptive" or name in FUSED_SOLVERS or diffrax_solver(name) is not None
    assert set(FUSED_SOLVERS) < set(SOLVERS)
    assert SWITCHING_NAMES == tuple(SWITCHING_FUNCTIONS)


@pytest.mark.parametrize(
    "level, leak_start, refused",
    [(45.0, 0.0, True), (36.0, 5.0, True), (35.0, 0.0, False), (45.0, 10.0, False)],
)
def test_a_tank_set_point_must_be_holdable_once_the_leak_opens(level, leak_start, refused):
    """(F_in_max/(discharge + leak))^2 = (416.667/70)^2 = 35.43 cm with the leak; a leak that
    opens after t1 (10 s) never lowers what the pump holds within the run."""
    data = {**TANK, "reference": {"kind": "constant", "value": level}}
    data["plant"] = {
        **TANK["plant"],
        "params": {**TANK["plant"]["params"], "leak_start": leak_start},
    }
    if not refused:
        assert scenario_from_dict(data).reference.fields["value"] == level
        return
    with pytest.raises(ConfigError) as caught:
        scenario_from_dict(data)
    message = str(caught.value)
    assert "leak" in message and "35.43 cm" in message and "\n" not in message


def test_the_leak_example_is_still_feasible():
    scenario = load_scenario(ROOT / "examples" / "conical_tank_leak.toml")
    assert scenario.plant.parameters().leak > 0
