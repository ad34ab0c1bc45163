"""An empty tank is filled: the law's model floor, one definition for the core and the bridge.

The printed inverse (5.9), u = A(h) y'* + discharge sqrt(h), is 0 at h = 0 whatever the
sliding variable is, so from x0 = [0] the printed law never opens the pump. Both the JAX core
(``ConicalTank.invert``) and the bridge (``PiSmcLaw``) evaluate the model terms at
max(h, MODEL_LEVEL_FLOOR) from ``smcjax._spec.tank``; these tests run the chapter-5 gains with
k = 20 (k Ts = 0.4 at Ts = 0.02 s, a contracting sampled loop) from an empty tank.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import equinox as eqx
import numpy as np
import pytest
from tank_helpers import gains_document

import smcjax
from smcjax._spec.tank import MODEL_LEVEL_FLOOR
from smcjax.bridge import (
    LoopConfig,
    PiSmcLaw,
    ProcessConfig,
    RealTimeLoop,
    SimIO,
    SimProcess,
    VirtualClock,
    load_gains,
    simulate_sampled,
)
from smcjax.plants import ConicalTank

GAINS = {"Kp": 105.0, "Ki": 4.2, "k": 20.0, "ksc": 1.5}
T1 = 40.0


def _empty_tank_document() -> dict:
    document = gains_document(GAINS, t1=T1, boundary=0.05)
    document["scenario"]["simulation"].update(x0=[0.0], dt=0.02, sample_time=0.02)
    return document


def load_gains_dict(document: dict, folder: Path):
    """The bridge's reading of a GAINS.json holding ``document``, written in ``folder``."""
    path = folder / "GAINS.json"
    path.write_text(json.dumps(document))
    return load_gains(path)


def _core_level(floor: float | None) -> tuple[np.ndarray, np.ndarray]:
    scenario = smcjax.scenario_from_dict(copy.deepcopy(_empty_tank_document()["scenario"]))
    system, params, x0, config = smcjax.build_closed_loop(scenario)
    if floor is not None:
        system = eqx.tree_at(lambda s: s.plant, system, ConicalTank(model_level_floor=floor))
    solution = smcjax.simulate(system, scenario.controller.gains, params, x0, config)
    return np.asarray(solution.ts), np.asarray(solution.states)[:, 0]


def test_one_floor_is_shared_by_the_core_and_the_bridge(tmp_path):
    assert MODEL_LEVEL_FLOOR > 0.0
    assert ConicalTank().model_level_floor == MODEL_LEVEL_FLOOR
    law = PiSmcLaw(load_gains_dict(_empty_tank_document(), tmp_path).gains)
    assert law.model_level_floor == MODEL_LEVEL_FLOOR


def test_simulate_fills_an_empty_tank_and_the_bridge_follows_it(tmp_path):
    t, level = _core_level(None)
    settled = t >= 20.0
    assert level[0] == 0.0
    assert np.all(np.abs(level[settled] - 30.0) < 0.3)
    # The bridge's ideal sampled loop is the same law on the same floor: it fills the tank
    # along the core's trace (to rounding, as in test_parity.py), not merely to the same end.
    trace = simulate_sampled(load_gains_dict(_empty_tank_document(), tmp_path))
    rows = trace.sample_rows
    np.testing.assert_allclose(
        trace.h[rows], np.interp(trace.t[rows], t, level), rtol=1e-6, atol=1e-9
    )


def test_without_the_floor_the_printed_law_never_fills_it(tmp_path):
    _, level = _core_level(0.0)
    assert np.all(level == 0.0)
    exact = PiSmcLaw(
        load_gains_dict(_empty_tank_document(), tmp_path).gains, model_level_floor=0.0
    )
    assert exact(0.0, 30.0) == 0.0


def test_the_real_time_loop_fills_an_empty_tank(tmp_path):
    config = load_gains_dict(_empty_tank_document(), tmp_path)
    plant = config.plant
    rig = SimProcess(ProcessConfig(plant=plant, level0=0.0, dt=0.02).ideal())
    law = PiSmcLaw(config.gains, config.settings, plant, sample_time=0.02)
    loop = RealTimeLoop(
        SimIO(rig, lambda: clock.now()),
        law,
        config.reference,
        plant,
        LoopConfig.for_plant(plant, period=0.02, duration=T1),
        clock=(clock := VirtualClock()),
    )
    loop.keep_rows = True
    summary = loop.run()
    assert summary.exit_code == 0
    levels = np.array([row.get("level_cm", np.nan) for row in loop.rows[:-1]])
    times = np.array([row["t_planned_s"] for row in loop.rows[:-1]])
    assert levels[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.abs(levels[times >= 20.0] - 30.0) < 0.3)
