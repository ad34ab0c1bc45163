"""Smooth closed loops on short horizons, one per tunable law, for the gradient tests.

Smooth means tanh switching, alpha = 2 (|s|^alpha is C^1 through s = 0) and no actuator limit,
so the cost is a smooth function of the gains and central differences converge to its
gradient. Every horizon is 0.5 s (50 steps): the compiled programs do not depend on it, the
run times do.
"""

import copy

import smcjax as sj

SMOOTH_CONTROLLER = {"alpha": 2.0, "switching": "tanh", "boundary": 0.5}
VDP = {
    "plant": {"name": "van_der_pol"},
    "reference": {"kind": "sine", "amplitude": 0.5, "omega": 2.0},
    "disturbance": {"kind": "sine", "amplitude": 2.0, "omega": 3.0},
    "simulation": {"t1": 0.5, "dt": 0.01, "x0": [0.3, -0.2]},
}
# The rig's 1500 LPH pump, and a 1 cm step from 10 cm: the inflow stays inside (0, F_in_max).
TANK = {
    "plant": {"name": "conical_tank", "params": {"F_in_max": 416.667}},
    "reference": {"kind": "constant", "value": 11.0},
    "simulation": {"t1": 0.5, "dt": 0.01, "x0": [10.0]},
}
# Gains of every tunable law, each with a stable, unsaturated closed loop on its plant.
CONTROLLER_CASES = {
    "pid": (VDP, {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0}),
    "smc": (VDP, {"lam": 5.0, "k": 5.0, "eps": 1.0}),
    "pid_smc_eq": (VDP, {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0, "eps": 1.0}),
    "pid_smc": (VDP, {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0, "k": 5.0, "ksc": 1.0}),
    "pi_smc": (TANK, {"Kp": 1.0, "Ki": 0.1, "k": 0.5, "ksc": 0.1}),
    "pi_2smc": (VDP, {"Kp": 2.0, "Ki": 5.0, "k1": 10.0, "k2": 20.0, "eps1": 1.0, "eps2": 1.0}),
    "pi_2smc_pd": (
        VDP,
        {"Kp": 2.0, "Ki": 5.0, "k1": 10.0, "k2": 20.0, "eps1": 1.0, "eps2": 1.0, "c": 5.0},
    ),
}


def smooth_scenario(name: str):
    """The smooth scenario of controller ``name``, every gain tuned in [gain/10, 10 gain]."""
    base, gains = CONTROLLER_CASES[name]
    data = copy.deepcopy(base)
    data["controller"] = {"name": name, "gains": dict(gains), **SMOOTH_CONTROLLER}
    data["tuning"] = {"bounds": {g: [v / 10.0, v * 10.0] for g, v in gains.items()}}
    return sj.scenario_from_dict(data)
