"""Synthetic logs with known parameters, integrated by SciPy (independent of the replay).

Each log holds a piecewise-constant input, changed at sample times, and the output measured
at the samples with Gaussian noise; the truth is integrated by ``solve_ivp`` at tight
tolerances over every sample interval, the level form (5.7) for the tank and the
second-order form for Van der Pol, neither of them the code under test.
"""

import csv

import numpy as np
from scipy.integrate import solve_ivp

#: Table 5.1 (R, H, discharge) with the rig's pump, 1500 LPH.
TANK_START = {"R": 17.5, "H": 70.0, "discharge": 55.0, "F_in_max": 416.667}
#: A rig that differs from Table 5.1: a wider cone and a larger outflow.
TANK_TRUTH = {"R": 18.4, "discharge": 61.0}
VDP_TRUTH = {"a": 2.4, "mu": 2.6, "b": 1.0}


def tank_scenario(x0=20.0, dt=0.02, **params) -> dict:
    return {
        "plant": {"name": "conical_tank", "params": {"F_in_max": 416.667, **params}},
        "controller": {
            "name": "pi_smc",
            "gains": {"Kp": 10.0, "Ki": 2.0, "k": 5.0, "ksc": 1.5},
            "boundary": 0.5,
        },
        "reference": {"kind": "constant", "value": 30.0},
        "simulation": {
            "t1": 100.0,
            "dt": dt,
            "x0": [x0],
            "mode": "sampled",
            "sample_time": 0.1,
        },
    }


def vdp_scenario(x0=(0.5, 0.0), dt=0.01) -> dict:
    return {
        "plant": {"name": "van_der_pol"},
        "controller": {
            "name": "pid_smc",
            "gains": {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0, "k": 5.0, "ksc": 1.0},
        },
        "simulation": {"t1": 10.0, "dt": dt, "x0": list(x0)},
    }


def _sample_times(rng, duration, period, jitter):
    n = int(round(duration / period)) + 1
    t = np.arange(n) * period
    if jitter:
        t[1:] += rng.uniform(0.0, jitter, n - 1)
    return t


def _steps(rng, n, low, high, hold):
    u = np.empty(n)
    k = 0
    while k < n:
        length = int(rng.integers(*hold))
        u[k : k + length] = rng.uniform(low, high)
        k += length
    return u


def _integrate(rhs, t, u, x0):
    x = np.empty((t.size, len(x0)))
    x[0] = x0
    for k in range(t.size - 1):
        sol = solve_ivp(rhs, (t[k], t[k + 1]), x[k], args=(u[k],), rtol=1e-11, atol=1e-11)
        x[k + 1] = sol.y[:, -1]
    return x


def tank_log(seed=0, duration=60.0, period=0.1, noise=0.02, jitter=0.0, h0=20.0, truth=None):
    """``(t, u, y, h)``: varied inflow in [120, 416] cm^3/s held 5 to 30 s, level noise."""
    truth = {**TANK_START, **TANK_TRUTH, **(truth or {})}
    rng = np.random.default_rng(seed)
    t = _sample_times(rng, duration, period, jitter)
    u = _steps(rng, t.size, 120.0, truth["F_in_max"], (50, 300))

    def rhs(_, h, inflow):
        area = np.pi * truth["R"] ** 2 * h[0] ** 2 / truth["H"] ** 2
        return [(inflow - truth["discharge"] * np.sqrt(max(h[0], 0.0))) / area]

    h = _integrate(rhs, t, u, [h0])[:, 0]
    return t, u, h + rng.normal(0.0, noise, t.size), h


def vdp_log(seed=0, duration=10.0, period=0.05, noise=0.01, x0=(0.5, 0.0), truth=None):
    """``(t, u, y)``: x1 of x1'' = -a x1 + mu (1 - x1^2) x1' + b u under input steps."""
    truth = {**VDP_TRUTH, **(truth or {})}
    rng = np.random.default_rng(seed)
    t = _sample_times(rng, duration, period, 0.0)
    u = _steps(rng, t.size, -2.0, 2.0, (10, 40))

    def rhs(_, x, inflow):
        return [
            x[1],
            -truth["a"] * x[0] + truth["mu"] * (1 - x[0] ** 2) * x[1] + truth["b"] * inflow,
        ]

    x = _integrate(rhs, t, u, list(x0))
    return t, u, x[:, 0] + rng.normal(0.0, noise, t.size)


def write_csv(path, columns: dict) -> None:
    """Columns of equal length, by name, as a CSV file (floats written exactly)."""
    names = list(columns)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in zip(*columns.values(), strict=True):
            writer.writerow([v if isinstance(v, str) else repr(float(v)) for v in row])


#: The shipped user plant (examples/dc_motor.py): its defaults, and a heavier, more damped arm.
MOTOR_START = {"J": 0.01, "b": 0.1, "K": 0.05, "R": 1.0, "mgl": 0.05}
MOTOR_TRUTH = {"J": 0.012, "b": 0.13}


def motor_log(seed=0, duration=2.0, period=0.01, noise=0.002, truth=None):
    """``(t, u, y)``: the arm angle of J theta'' = -b theta' + K (u - K theta') / R
    - mgl sin(theta) under voltage steps in [-10, 10] V held 0.2 to 0.6 s, angle noise."""
    p = {**MOTOR_START, **MOTOR_TRUTH, **(truth or {})}
    rng = np.random.default_rng(seed)
    t = _sample_times(rng, duration, period, 0.0)
    u = _steps(rng, t.size, -10.0, 10.0, (20, 60))

    def rhs(_, x, volts):
        torque = -p["b"] * x[1] + p["K"] * (volts - p["K"] * x[1]) / p["R"]
        return [x[1], (torque - p["mgl"] * np.sin(x[0])) / p["J"]]

    x = _integrate(rhs, t, u, [0.0, 0.0])
    return t, u, x[:, 0] + rng.normal(0.0, noise, t.size)
