"""Scenarios of the validation and sensitivity tests: small, so that they compile fast."""

import copy

import pytest

# The 1-SMC on Van der Pol (tests/robust/test_robust.py's): a model-based law, so that a
# mismatch of the true plant's parameters shows, which compiles fast.
VDP = {
    "plant": {"name": "van_der_pol"},
    "controller": {"name": "smc", "gains": {"lam": 5.0, "k": 5.0, "eps": 1.0}, "u_limit": 200.0},
    "reference": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
    "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    "simulation": {"t1": 0.3, "dt": 0.01, "x0": [0.05, 0.0]},
    "tuning": {"bounds": {"lam": [0.5, 50.0], "k": [0.5, 50.0]}},
    "robust": {
        "distribution": {
            "a": {"kind": "uniform", "rel": 0.2},
            "mu": {"kind": "normal", "std": 0.1},
        }
    },
}


@pytest.fixture
def vdp():
    """A fresh copy of :data:`VDP` (a scenario dict)."""
    return copy.deepcopy(VDP)
