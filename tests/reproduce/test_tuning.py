"""``tune_seeds`` runs the search of ``smcjax.tune``: same optimiser, box and keys, with the
swarm's costs from the loop's batched program."""

import numpy as np
import pytest

import smcjax as sj
from smcjax._reproduce.runs import Batch, Settings, closed_loop, tune_seeds

SCENARIO = {
    "plant": {"name": "van_der_pol"},
    "controller": {
        "name": "pid_smc",
        "gains": {"Kp": 105.0, "Ki": 8.0, "Kd": 0.8, "k": 35.0, "ksc": 1.5},
        "u_limit": 200.0,
    },
    "reference": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
    "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    "simulation": {"t1": 0.5, "dt": 0.01, "x0": [0.05, 0.0]},
    "tuning": {
        "bounds": {"Kp": [1.0, 300.0], "k": [1.0, 100.0]},
        "log_scale": ["Kp"],
        "weights": {"chattering": 1e-6},
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["mpso", "pso"])
def test_tune_seeds_is_the_search_of_tune(algorithm):
    scenario = sj.scenario_from_dict(SCENARIO)
    settings = Settings(
        True, particles=6, subswarms=2, iterations=3, convergence_seeds=1, all_corners=False
    )
    expected = sj.tune(
        scenario,
        algorithm=algorithm,
        particles=6,
        subswarms=2,
        iterations=3,
        seed=1,
        checkpoint_every=3,
    )
    batch = Batch(scenario, *closed_loop(scenario), settings.particles)
    found = tune_seeds(batch, settings, algorithm=algorithm, seeds=(1,))
    np.testing.assert_allclose(found.history[0], expected.history, rtol=1e-9)
    for name in ("Kp", "k"):
        assert found.gains[0][name] == pytest.approx(expected.gains[name], rel=1e-9)
    # the batched program's cost of the best gains is the tuner's own re-evaluation
    run = batch.run(found.gains[0])
    assert run.cost == pytest.approx(expected.cost, rel=1e-9)
