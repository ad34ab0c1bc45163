"""Shared fixtures for the core tests: small inline scenarios and one-call rollouts.

Every rollout compiles once per (system, config) pair, so the tests keep the number of
distinct configurations small and reuse the compiled functions wherever they can.
"""

import pytest

import smcjax as sj

# A smooth closed loop (tanh switching, alpha = 2, no actuator limit) on the Van der Pol
# oscillator: its right-hand side is C-infinity, so the fixed-step solvers show their
# textbook orders. The gains keep the closed-loop poles within about -10 1/s, which puts
# dt <= 1/16 s in the asymptotic regime of every solver.
SMOOTH_VDP_GAINS = {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0, "k": 5.0, "ksc": 1.0}


def _smooth_vdp_dict(t1=1.0, dt=0.01, **simulation):
    return {
        "plant": {"name": "van_der_pol"},
        "controller": {
            "name": "pid_smc",
            "gains": dict(SMOOTH_VDP_GAINS),
            "alpha": 2.0,
            "switching": "tanh",
            "boundary": 0.5,
        },
        "reference": {"kind": "sine", "amplitude": 0.5, "omega": 2.0},
        "disturbance": {"kind": "sine", "amplitude": 2.0, "omega": 3.0},
        "simulation": {"t1": t1, "dt": dt, "x0": [0.3, -0.2], **simulation},
    }


def _build(data):
    scenario = sj.scenario_from_dict(data)
    return (scenario, *sj.build_closed_loop(scenario))


def _run(data, **kwargs):
    scenario, system, params, x0, config = _build(data)
    sol = sj.simulate(system, scenario.controller.gains, params, x0, config, **kwargs)
    return scenario, system, sol


@pytest.fixture(scope="session")
def smooth_vdp():
    """Factory ``(t1, dt, **simulation) -> dict`` of the smooth Van der Pol scenario
    (pid_smc, tanh, alpha = 2, sine reference 0.5 sin 2t, disturbance 2 sin 3t)."""
    return _smooth_vdp_dict


@pytest.fixture(scope="session")
def build_scenario():
    """``build_scenario(dict) -> (scenario, system, params, x0, config)``."""
    return _build


@pytest.fixture(scope="session")
def run_scenario():
    """``run_scenario(dict, **kwargs) -> (scenario, system, solution)``: the scenario with
    its own gains, through the jitted ``smcjax.simulate``."""
    return _run
