"""The chattering tests' scenarios: the issue's super-twisting law on Van der Pol behind an
actuator lag of 0.01 s, fine enough in dt (0.5 ms, 8 steps per period of its 265 rad/s
cycle) to resolve the cycle, short enough (1 s) to stay fast."""

SUPER_TWISTING = {"name": "super_twisting", "gains": {"lam": 10.0, "k1": 12.0, "k2": 20.0}}
# A relay on the same surface: s' = -eps sign(s).
RELAY = {"name": "smc", "gains": {"lam": 10.0, "k": 0.0, "eps": 20.0}, "switching": "sign"}


def vdp_dict(controller=None, *, lag=0.01, **simulation):
    data = {
        "plant": {"name": "van_der_pol"},
        "controller": {"switching": "sign", "u_limit": 200.0, **(controller or SUPER_TWISTING)},
        "reference": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
        "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
        "simulation": {"t1": 1.0, "dt": 0.0005, "x0": [0.05235987755982988, 0.0], **simulation},
    }
    if lag is not None:
        data["actuator"] = {"lag": lag}
    return data
