"""Parity of ``[plant] scale`` and ``u_limit`` between the JAX core and the NumPy bridge.

``scale`` has one meaning on both sides: it multiplies the true plant's parameters (the
simulated tank) and leaves the controller's model at the nominal values; ``u_limit``
narrows the true pump's [0, F_in_max]. The bridge reads the same GAINS.json through the
shared schema, so with an ideal sensor and valve its sampled loop must give the level of
``smcjax simulate --mode sampled`` at every sample within 1e-6 relative (the tolerance and
the method of tests/bridge/test_parity.py). Short horizons keep both runs small.
"""

from __future__ import annotations

import numpy as np
import pytest
from tank_helpers import gains_document
from test_parity import core_run

from smcjax.bridge import load_gains, parse_gains, simulate_sampled

CASES = {
    # The scaled rig drains faster and is narrower than the law's model believes.
    "scale": dict(scale={"discharge": 1.1, "R": 0.9, "F_in_max": 1.05}, u_limit=None),
    # The actuator limit below F_in_max: the pump saturates at u_limit, not at F_in_max.
    "u_limit": dict(scale={}, u_limit=300.0),
    "scale and u_limit": dict(scale={"H": 1.2, "discharge": 0.95}, u_limit=350.0),
}


def _document(scale, u_limit) -> dict:
    document = gains_document(
        {"Kp": 10.0, "Ki": 2.0, "k": 5.0, "ksc": 1.5},
        reference={"kind": "constant", "value": 25.0},
        t1=40.0,
    )
    document["scenario"]["plant"]["scale"] = scale
    document["scenario"]["controller"]["u_limit"] = u_limit
    return document


def test_scale_reaches_the_true_plant_only():
    config = parse_gains(_document(**CASES["scale"]))
    assert config.plant.discharge == pytest.approx(55.0 * 1.1)
    assert config.plant.R == pytest.approx(17.5 * 0.9)
    assert config.model.discharge == 55.0 and config.model.R == 17.5
    assert config.output_limits == (0.0, pytest.approx(416.6667 * 1.05))
    limited = parse_gains(_document(**CASES["u_limit"]))
    assert limited.output_limits == (0.0, 300.0) and limited.model == limited.plant


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_bridge_matches_core_with_scale_and_u_limit(case, cli, tmp_path):
    document = _document(**CASES[case])
    core, _ = core_run(cli, tmp_path, document)
    config = load_gains(tmp_path / "GAINS.json")
    bridge = simulate_sampled(config)
    assert core["t"].shape == bridge.t.shape
    rows = bridge.sample_rows
    level_error = np.abs(bridge.h[rows] - core["h"][rows]) / np.maximum(
        np.abs(core["h"][rows]), 1e-9
    )
    assert level_error.max() <= 1e-6, f"level differs by {level_error.max():.3g} (relative)"
    np.testing.assert_allclose(bridge.u[rows], core["u"][rows], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(bridge.s[rows], core["s"][rows], rtol=1e-6, atol=1e-6)
    # The pump saturates at the true plant's upper limit, and with scale the model differs.
    assert np.isclose(bridge.u[rows].max(), config.output_limits[1])
    if document["scenario"]["plant"]["scale"]:
        assert config.model != config.plant
