"""smcjax's closed loops against independent SciPy references.

Each reference is written here from the equations alone, in NumPy, with its own control law
(no smcjax function is called): the plant from Lagrange's equations or the mass balance, the
law from the convention e = y_d - y, I = int e and the reaching law it imposes. SciPy's DOP853
(rtol 1e-10, atol 1e-12, split at every discontinuity of d(t)) integrates it; smcjax's rk4
trace at dt = 1e-3 must agree at the grid points to 1e-6 (absolute + relative).

Switching is tanh (smooth) and there is no active actuator limit, so both integrators are
accurate; the gains keep the fastest closed-loop pole near -50 1/s, where rk4 at dt = 1e-3 is
well inside 1e-6 (with the thesis's Kp = 105, Kd = 0.8 the pole is -131 1/s and rk4's error
in the first milliseconds is ~3e-6, shrinking 16x when dt halves: truncation, not a model
difference).

The nonsingular terminal example is checked where its step matters, over the reaching
transient of its first 0.2 s, against Radau at its own dt and to a stated tolerance of its own
(its test says why it is wider).
"""

import math
import tomllib
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

DT = 1e-3
TOL = 1e-6


def tanh_switch(s, phi):
    return np.tanh(s / phi)


def abs_pow(s, alpha):
    return np.abs(s) ** alpha


def dop853_on_grid(rhs, z0, t1, breaks=()):
    """Integrate ``rhs`` with DOP853 piecewise between ``breaks``; sample it on t_n = n DT."""
    ts = np.arange(int(round(t1 / DT)) + 1) * DT
    edges = [0.0, *breaks, t1]
    out = np.empty((ts.size, len(z0)))
    z = np.asarray(z0, dtype=float)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sol = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
        assert sol.success
        z = sol.y[:, -1]
        inside = (ts >= a - 1e-12) & (ts <= b + 1e-12)
        out[inside] = sol.sol(ts[inside]).T
    return ts, out


def smcjax_trace(run_scenario, data):
    """smcjax's displayed states with the integral appended, and u, on the same grid."""
    _, _, sol = run_scenario(data)
    assert not bool(sol.diverged)
    states = np.column_stack([np.asarray(sol.states), np.asarray(sol.controller_state)])
    return np.asarray(sol.ts), states, np.asarray(sol.u)


def assert_close(got, expected, mask=None):
    """|got - expected| <= TOL + TOL |expected| elementwise (on the rows selected by mask)."""
    if mask is not None:
        got, expected = got[mask], expected[mask]
    np.testing.assert_allclose(got, expected, rtol=TOL, atol=TOL)


# --- inverted pendulum, PID-SMC, pulse disturbance ----------------------------------------

M, m, I, l, g = 1.0, 0.1, 0.006, 0.3, 9.8  # Table 2.1


def pendulum_affine(theta, omega):
    """theta'' = F + G u for theta measured from upright, b = 0 (Lagrange, reduced)."""
    s, c = math.sin(theta), math.cos(theta)
    D = (M + m) * (I + m * l**2) - (m * l * c) ** 2
    F = ((M + m) * m * g * l * s - (m * l * omega) ** 2 * s * c) / D
    return F, -m * l * c / D


def pid_smc_target(e, de, integral, ydd, gains, alpha, phi):
    """y''* making s = Kp e + Kd e' + Ki I obey s' = -k s - ksc |s|^alpha sw(s)."""
    Kp, Ki, Kd, k, ksc = (gains[n] for n in ("Kp", "Ki", "Kd", "k", "ksc"))
    s = Kp * e + Kd * de + Ki * integral
    law = k * s + ksc * abs_pow(s, alpha) * tanh_switch(s, phi)
    return ydd + (Ki * e + Kp * de + law) / Kd


def test_pendulum_pid_smc_with_pulse(run_scenario):
    """Stabilisation from pi/60 under PID-SMC, hit by a rectangular pulse of area 1 on
    [0.5, 0.55) s entering theta''.

    Away from the pulse the traces agree to 1e-6. Across it they cannot: fixed-step rk4 sees
    the jumps of d(t) at its stage times, and with the pulse edges on grid points the last
    stage of the step ending at an edge reads the value after the jump, so omega is off by
    about (dt/6) (area/width) while the pulse lasts (an O(dt) error; the two edges cancel
    to first order). That bound is checked there; after the loop has rejected the pulse the
    traces agree to 1e-6 again.
    """
    gains = {"Kp": 40.0, "Ki": 4.0, "Kd": 0.8, "k": 35.0, "ksc": 1.5}
    alpha, phi = 1.5, 0.05
    area, start, width, t1 = 1.0, 0.5, 0.05, 1.5

    def rhs(t, z):
        theta, omega, integral = z
        e, de = -theta, -omega
        target = pid_smc_target(e, de, integral, 0.0, gains, alpha, phi)
        F, G = pendulum_affine(theta, omega)
        u = (target - F) / G
        d = area / width if start <= t < start + width else 0.0
        return [omega, F + G * u + d, e]

    ts, ref = dop853_on_grid(rhs, [math.pi / 60, 0.0, 0.0], t1, breaks=(start, start + width))
    data = {
        "plant": {"name": "inverted_pendulum"},
        "controller": {
            "name": "pid_smc",
            "gains": gains,
            "alpha": alpha,
            "switching": "tanh",
            "boundary": phi,
        },
        "reference": {"kind": "constant", "value": 0.0},
        "disturbance": {"kind": "pulse", "area": area, "start": start, "width": width},
        "simulation": {"t1": t1, "dt": DT, "x0": [math.pi / 60, 0.0]},
    }
    _, got, u = smcjax_trace(run_scenario, data)
    outside = (ts < start - 0.5 * DT) | (ts > start + width + 0.35)
    assert_close(got, ref, outside)
    jump_error = DT / 6 * area / width  # the stage error in omega while the pulse lasts
    assert np.max(np.abs(got[:, 1] - ref[:, 1])) <= 1.5 * jump_error
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) <= 1.5 * jump_error * width
    u_ref = []
    for theta, omega, integral in ref:
        F, G = pendulum_affine(theta, omega)
        u_ref.append((pid_smc_target(-theta, -omega, integral, 0.0, gains, alpha, phi) - F) / G)
    u_ref = np.array(u_ref)
    assert_close(u / np.max(np.abs(u_ref)), u_ref / np.max(np.abs(u_ref)), outside)


# --- cart-pole, first-order SMC, cart friction, sine disturbance ---------------------------


def cart_pole_accelerations(v, theta, omega, force, b):
    """Solve Lagrange's equations of the cart-pole (pendulum centre of mass at
    (x + l sin th, l cos th), theta from upright) for (x'', theta''):

        (M+m) x'' + m l cos th theta'' = force - b v + m l omega^2 sin th
        m l cos th x'' + (I + m l^2) theta'' = m g l sin th
    """
    s, c = math.sin(theta), math.cos(theta)
    mass = np.array([[M + m, m * l * c], [m * l * c, I + m * l**2]])
    rhs = np.array([force - b * v + m * l * omega**2 * s, m * g * l * s])
    return np.linalg.solve(mass, rhs)


def test_cart_pole_smc(run_scenario):
    """The full 4-state cart-pole with cart friction b = 0.2 under s = e' + lam e,
    s' = -k s - eps sw(s), disturbed by 0.5 sin 2t in theta''. The controller knows the
    friction (it is part of the model) but not the disturbance."""
    lam, k, eps, phi, b, t1 = 10.0, 35.0, 1.5, 0.05, 0.2, 2.0

    def rhs(t, z):
        x, v, theta, omega, integral = z
        e, de = -theta, -omega
        s = de + lam * e
        target = lam * de + k * s + eps * tanh_switch(s, phi)
        F = cart_pole_accelerations(v, theta, omega, 0.0, b)[1]
        G = cart_pole_accelerations(v, theta, omega, 1.0, b)[1] - F
        u = (target - F) / G
        x_acc, theta_acc = cart_pole_accelerations(v, theta, omega, u, b)
        return [v, x_acc, omega, theta_acc + 0.5 * math.sin(2 * t), e]

    x0 = [0.0, 0.1, math.pi / 60, 0.0]
    _, ref = dop853_on_grid(rhs, [*x0, 0.0], t1)
    data = {
        "plant": {"name": "cart_pole", "params": {"b": b}},
        "controller": {
            "name": "smc",
            "gains": {"lam": lam, "k": k, "eps": eps},
            "switching": "tanh",
            "boundary": phi,
        },
        "reference": {"kind": "constant", "value": 0.0},
        "disturbance": {"kind": "sine", "amplitude": 0.5, "omega": 2.0},
        "simulation": {"t1": t1, "dt": DT, "x0": x0},
    }
    _, got, _ = smcjax_trace(run_scenario, data)
    assert np.ptp(ref[:, 0]) > 0.05, "the cart must move"
    assert_close(got, ref)


# --- Van der Pol, PID-SMC, sine reference, d = 10 sin t -----------------------------------


def test_van_der_pol_pid_smc_tracking(run_scenario):
    """Thesis Example 2: y_d = 0.1 sin t, d = 10 sin t, PID-SMC with the power-rate
    exponential reaching law; (2.47) with a = 2, mu = 3, b = 1."""
    gains = {"Kp": 40.0, "Ki": 8.0, "Kd": 0.8, "k": 35.0, "ksc": 1.5}
    alpha, phi, t1 = 1.5, 0.05, 2.0
    a, mu, b = 2.0, 3.0, 1.0

    def rhs(t, z):
        x1, x2, integral = z
        yd, dyd, ddyd = 0.1 * math.sin(t), 0.1 * math.cos(t), -0.1 * math.sin(t)
        target = pid_smc_target(yd - x1, dyd - x2, integral, ddyd, gains, alpha, phi)
        F = -a * x1 + mu * (1 - x1**2) * x2
        u = (target - F) / b
        return [x2, F + b * u + 10 * math.sin(t), yd - x1]

    _, ref = dop853_on_grid(rhs, [math.pi / 60, 0.0, 0.0], t1)
    data = {
        "plant": {"name": "van_der_pol"},
        "controller": {
            "name": "pid_smc",
            "gains": gains,
            "alpha": alpha,
            "switching": "tanh",
            "boundary": phi,
        },
        "reference": {"kind": "sine", "amplitude": 0.1, "omega": 1.0},
        "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
        "simulation": {"t1": t1, "dt": DT, "x0": [math.pi / 60, 0.0]},
    }
    _, got, _ = smcjax_trace(run_scenario, data)
    assert_close(got, ref)


# --- conical tank, PI-SMC, unknown leak and disturbance -----------------------------------


def test_conical_tank_pi_smc(run_scenario):
    """Level control at 3 cm (Table 5.1 tank: R = 17.5 cm, H = 70 cm, k = 55) integrated in
    the volume V = pi R^2 h^3 / (3 H^2), with a leak of 2 sqrt(h) cm^3/s and a level-rate
    disturbance 0.02 sin 3t the controller does not know. s = Kp e + Ki I,
    y'* = y_d' + (Ki e + k s + ksc |s|^alpha sw(s)) / Kp, u = A(h) y'* + k sqrt(h) clipped to
    [0, F_in_max] (with conditional integration while clipped; inactive here)."""
    R, H, discharge, f_max, leak = 17.5, 70.0, 55.0, 400.0 / 3.6, 2.0
    gains = {"Kp": 105.0, "Ki": 4.2, "k": 35.0, "ksc": 1.5}
    alpha, phi, t1, h0, setpoint = 1.5, 0.05, 3.0, 2.9, 3.0

    def level(V):
        return np.cbrt(3 * H**2 * max(V, 0.0) / (math.pi * R**2))

    def law(h, integral):
        area = math.pi * R**2 * h**2 / H**2
        e = setpoint - h
        s = gains["Kp"] * e + gains["Ki"] * integral
        rate = (
            gains["Ki"] * e
            + gains["k"] * s
            + gains["ksc"] * abs_pow(s, alpha) * tanh_switch(s, phi)
        ) / gains["Kp"]
        u_raw = area * rate + discharge * math.sqrt(h)
        return e, area, u_raw, min(max(u_raw, 0.0), f_max)

    def rhs(t, z):
        h = level(z[0])
        e, area, u_raw, u = law(h, z[1])
        winding = e * (u_raw - u) > 0
        outflow = (discharge + leak) * math.sqrt(h)
        return [u - outflow + area * 0.02 * math.sin(3 * t), 0.0 if winding else e]

    V0 = math.pi * R**2 * h0**3 / (3 * H**2)
    _, ref = dop853_on_grid(rhs, [V0, 0.0], t1)
    u_ref = np.array([law(level(V), integral)[2] for V, integral in ref])
    ref[:, 0] = [level(V) for V in ref[:, 0]]
    assert 0.0 < u_ref.min() and u_ref.max() < f_max, "the pump limit must stay inactive"
    data = {
        "plant": {"name": "conical_tank", "params": {"leak": leak}},
        "controller": {
            "name": "pi_smc",
            "gains": gains,
            "alpha": alpha,
            "switching": "tanh",
            "boundary": phi,
        },
        "reference": {"kind": "constant", "value": setpoint},
        "disturbance": {"kind": "sine", "amplitude": 0.02, "omega": 3.0},
        "simulation": {"t1": t1, "dt": DT, "x0": [h0]},
    }
    _, got, u = smcjax_trace(run_scenario, data)
    assert_close(got, ref)
    assert_close(u, u_ref)


# --- Van der Pol, nonsingular terminal SMC: the example's reaching transient --------------

TERMINAL_EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "terminal_van_der_pol.toml"


def test_terminal_example_reaching_transient(run_scenario):
    """examples/terminal_van_der_pol.toml, at its own dt, over its first 0.2 s against Radau
    (rtol 1e-10, atol 1e-12): states within 1e-5, u within 5e-3 (|u| reaches 19 there).

    s = e + Phi(e') / beta, Phi(e') = e' (e'^2 + eps^2)^((gamma - 1)/2), and the law demands
    y''* = y_d'' + beta e' / Phi'(e') + k sat(s / phi) (docs/derivations.md, "Nonsingular
    terminal SMC"). Inside the layer, entered at 0.013 s, s decays at the rate
    (k / (beta phi)) Phi'(e'), up to about 370 1/s while e' is near 0.37: sat's kink and that
    rate make rk4's error larger than in the tests above (measured at dt = 1e-3: 1.6e-3 in u,
    4.4e-6 in x2; at dt = 0.01, beyond rk4's stability bound in the layer, 9.3 in u). The
    actuator limit stays inactive (checked), so the reference needs no clipping.
    """
    data = tomllib.loads(TERMINAL_EXAMPLE.read_text())
    assert data["plant"] == {"name": "van_der_pol"}  # (2.47) with a = 2, mu = 3, b = 1
    assert data["reference"] == {"kind": "sine", "amplitude": 0.1, "omega": 1.0}
    assert data["disturbance"] == {"kind": "sine", "amplitude": 10.0, "omega": 1.0}
    controller, simulation = data["controller"], data["simulation"]
    assert controller["switching"] == "sat"
    beta, gamma, k, eps = (controller["gains"][n] for n in ("beta", "gamma", "k", "eps"))
    phi, u_limit, dt, t1 = controller["boundary"], controller["u_limit"], simulation["dt"], 0.2
    a, mu, b = 2.0, 3.0, 1.0

    def law(t, x1, x2):
        yd, dyd, ddyd = 0.1 * math.sin(t), 0.1 * math.cos(t), -0.1 * math.sin(t)
        e, de = yd - x1, dyd - x2
        q = de * de + eps * eps
        s = e + de * q ** ((gamma - 1) / 2) / beta
        equivalent = beta * de * q ** ((3 - gamma) / 2) / (gamma * de * de + eps * eps)
        target = ddyd + equivalent + k * min(max(s / phi, -1.0), 1.0)
        F = -a * x1 + mu * (1 - x1**2) * x2
        return e, F, (target - F) / b

    def rhs(t, z):
        x1, x2, _ = z
        e, F, u = law(t, x1, x2)
        return [x2, F + b * u + 10 * math.sin(t), e]

    ts = np.arange(int(round(t1 / dt)) + 1) * dt
    sol = solve_ivp(
        rhs,
        (0.0, t1),
        [*simulation["x0"], 0.0],
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
    )
    assert sol.success
    ref = sol.sol(ts).T
    u_ref = np.array([law(t, x1, x2)[2] for t, (x1, x2, _) in zip(ts, ref, strict=True)])
    assert np.max(np.abs(u_ref)) < u_limit, "the actuator limit must stay inactive"
    got_ts, got, u = smcjax_trace(run_scenario, {**data, "simulation": {**simulation, "t1": t1}})
    np.testing.assert_allclose(got_ts, ts, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5)
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=5e-3)
