"""smcjax's plants and closed loops as python-control systems (smcjax.interop.python_control).

The linearisation is checked against A, B derived by hand from the plants' equations
(docs/derivations.md), the nonlinear systems against ``smcjax simulate`` of the same
scenario, and every family of bad input against one ConfigError line.
"""

import ast
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._spec.registry import PLANTS

control = pytest.importorskip("control")

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
FAMILIES = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
# python-control's solve_ivp, tight enough that its own error is far below the 1e-6 compared.
TIGHT = {"solve_ivp_method": "DOP853", "solve_ivp_kwargs": {"rtol": 1e-11, "atol": 1e-12}}


def read_trace(path):
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {key: np.array([float(row[key]) for row in rows]) for key in rows[0]}


def write_toml(path, data):
    path.write_text(tomli_w.dumps(data))
    return path


def example(name, **edits):
    """An example scenario's document with whole tables replaced."""
    import tomllib

    data = tomllib.loads((EXAMPLES / name).read_text())
    data.update(edits)
    return data


# --- linearise: exact Jacobians against the hand-derived models --------------------------


@pytest.mark.parametrize("overrides", [{}, {"M": 2.0, "m": 0.3, "l": 0.5, "I": 0.01}])
def test_linearise_pendulum_upright_is_the_analytic_model(overrides):
    # theta'' = [(M+m) m g l sin th - m^2 l^2 w^2 sin th cos th - m l cos th u] / D(th),
    # D = (M+m)(I+m l^2) - m^2 l^2 cos^2 th (docs/derivations.md, "Pendulum"). At th = w = 0,
    # u = 0 the numerator and dD/dth vanish, so d theta''/d th = (M+m) m g l / D0,
    # d theta''/d w = 0 (w^2) and d theta''/d u = -m l / D0, D0 = (M+m)(I+m l^2) - m^2 l^2.
    p = sj.plants.PendulumParams()._replace(**overrides)
    D0 = (p.M + p.m) * (p.I + p.m * p.l**2) - (p.m * p.l) ** 2
    A = np.array([[0.0, 1.0], [(p.M + p.m) * p.m * p.g * p.l / D0, 0.0]])
    B = np.array([[0.0], [-p.m * p.l / D0]])
    lin = sj.linearise("inverted_pendulum", [0.0, 0.0], 0.0, params=overrides or None)
    assert isinstance(lin, control.StateSpace)
    np.testing.assert_allclose(lin.A, A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lin.B, B, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(lin.C, [[1.0, 0.0]])
    np.testing.assert_array_equal(lin.D, [[0.0]])
    assert lin.input_labels == ["u"] and lin.output_labels == ["y"]
    assert lin.state_labels == ["theta", "omega"]
    # its poles are the upright pendulum's +-sqrt(A21): one unstable
    poles = np.sort(control.poles(lin).real)
    np.testing.assert_allclose(poles, [-math.sqrt(A[1, 0]), math.sqrt(A[1, 0])], rtol=1e-12)


def test_linearise_the_tank_in_its_volume_and_in_its_level():
    # V' = u - k sqrt(h), h = (3 H^2 V / (pi R^2))^(1/3), A(h) = pi R^2 h^2 / H^2 = dV/dh
    # (docs/derivations.md, "Conical tank"). At the level h0 that u0 = k sqrt(h0) holds:
    # in V, a = -k / (2 sqrt(h0) A(h0)), b = 1, c = dh/dV = 1 / A(h0); in h (h' = V'/A(h)),
    # the same a, b = 1 / A(h0), c = 1.
    p = sj.plants.ConicalTankParams()
    h0 = 3.0  # u0 = 95.3 cm^3/s, inside the pump range [0, F_in_max]
    area = math.pi * p.R**2 * h0**2 / p.H**2
    V0 = math.pi * p.R**2 * h0**3 / (3 * p.H**2)
    u0 = p.discharge * math.sqrt(h0)
    a = -p.discharge / (2 * math.sqrt(h0) * area)
    volume = sj.linearise("conical_tank", [V0], u0)
    level = sj.linearise("conical_tank", [h0], u0, coordinates="display")
    for lin, b, c in ((volume, 1.0, 1.0 / area), (level, 1.0 / area, 1.0)):
        np.testing.assert_allclose(lin.A, [[a]], rtol=1e-12)
        np.testing.assert_allclose(lin.B, [[b]], rtol=1e-12)
        np.testing.assert_allclose(lin.C, [[c]], rtol=1e-12)
    assert volume.state_labels == ["x[0]"] and level.state_labels == ["h"]
    # a change of coordinates leaves the transfer function u -> y as it is
    for w in (0.01, 0.3, 5.0):
        assert control.evalfr(volume, 1j * w) == pytest.approx(control.evalfr(level, 1j * w))


def test_linearise_a_scenario_uses_its_plant_and_parameters():
    scenario = sj.load_scenario(EXAMPLES / "van_der_pol_tracking.toml")
    lin = sj.linearise(scenario, [0.5, -1.0], 2.0, name="vdp")
    p = scenario.plant.parameters()
    # x1'' = -a x1 + mu (1 - x1^2) x2 + b u (2.47)
    x1, x2 = 0.5, -1.0
    A = [[0.0, 1.0], [-p.a - 2 * p.mu * x1 * x2, p.mu * (1 - x1**2)]]
    np.testing.assert_allclose(lin.A, A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lin.B, [[0.0], [p.b]], rtol=0, atol=1e-12)
    assert lin.name == "vdp"


def test_a_users_plant_linearises_and_simulates_as_the_built_in_ones():
    # examples/dc_motor.py: theta'' = -(b/J + K^2/(J R)) omega - (mgl/J) sin(theta)
    # + K/(J R) u, its coefficients from ``prepare``; a parameter override reaches them.
    scenario = sj.load_scenario(EXAMPLES / "dc_motor_position.toml")
    p = scenario.plant.parameters()._replace(R=2.0)
    damping, gravity, gain = p.b / p.J + p.K**2 / (p.J * p.R), p.mgl / p.J, p.K / (p.J * p.R)
    theta, omega, u = 0.7, 0.3, 1.5
    lin = sj.linearise(scenario, [theta, omega], u, params={"R": 2.0})
    A = [[0.0, 1.0], [-gravity * math.cos(theta), -damping]]
    np.testing.assert_allclose(lin.A, A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lin.B, [[0.0], [gain]], rtol=0, atol=1e-12)
    assert lin.state_labels == ["theta", "omega"]
    motor = sj.to_control(scenario.plant.plant())
    assert motor.params == scenario.plant.info.default_params()._asdict()
    rate = motor.dynamics(0.0, [theta, omega], [u, 0.0], params={"R": 2.0})
    expected = [omega, -damping * omega - gravity * math.sin(theta) + gain * u]
    np.testing.assert_allclose(rate, expected, rtol=1e-14)


# --- to_control: the nonlinear systems against smcjax simulate ----------------------------


@pytest.mark.slow
def test_to_control_van_der_pol_matches_smcjax_simulate_of_the_open_loop(cli, tmp_path):
    # The thesis's Van der Pol example (d = 10 sin t) with controller none: u = 0. The
    # disturbance enters python-control's system through its input d, from a signal
    # generator (inputs are otherwise interpolated linearly between samples).
    data = example(
        "van_der_pol_tracking.toml",
        controller={"name": "none", "gains": {}},
        simulation={"t1": 10.0, "dt": 0.001, "x0": [0.5, 0.0], "solver": "rk4"},
    )
    del data["tuning"]
    scenario = write_toml(tmp_path / "open.toml", data)
    run = cli("simulate", scenario, "--out", tmp_path / "trace.csv", "--quiet", "--json")
    assert run.returncode == 0, run.stderr
    trace = read_trace(tmp_path / "trace.csv")
    assert np.all(trace["u"] == 0.0)

    plant = sj.to_control(sj.load_scenario(scenario), name="plant")
    amplitude, omega = data["disturbance"]["amplitude"], data["disturbance"]["omega"]
    disturbance = control.nlsys(
        None,
        lambda t, x, u, params: np.array([amplitude * np.sin(omega * t)]),
        inputs=0,
        outputs=["d"],
        name="disturbance",
    )
    loop = control.interconnect(
        [plant, disturbance], inplist=["plant.u"], outlist=["plant.y"], name="open_loop"
    )
    every = slice(None, None, 10)  # python-control's output at every 10th row (0.01 s)
    ts = trace["t"][every]
    response = control.input_output_response(
        loop, ts, np.zeros_like(ts), data["simulation"]["x0"], **TIGHT
    )
    assert np.max(np.abs(trace["x1"])) > 1.0  # the oscillator, not a decay to rest
    np.testing.assert_allclose(response.outputs, trace["x1"][every], rtol=0, atol=1e-6)
    np.testing.assert_allclose(response.states[1], trace["x2"][every], rtol=0, atol=1e-6)


@pytest.mark.slow
def test_to_control_closed_loop_of_a_gains_document_matches_smcjax_simulate(cli, tmp_path):
    # PID-SMC on the pendulum, continuous mode, a constant reference: the closed loop with
    # input y_d held at the scenario's value follows the same trajectory, its u included
    # (both integrated to tolerances far below the 1e-6 compared; a fixed-step RK4 loses its
    # order at u's kinks, where the law leaves the actuator limit or the boundary layer).
    from smcjax._spec.schema import gains_document

    data = example(
        "pendulum_stabilisation.toml",
        reference={"kind": "constant", "value": 0.02},
        disturbance={"kind": "constant", "value": 0.5},
        simulation={
            "t1": 1.0,
            "dt": 0.0005,
            "x0": [0.1, 0.0],
            "mode": "continuous",
            "solver": "adaptive",  # Tsit5 at rtol 1e-10: u's kinks (the limit, sat) are exact
        },
    )
    scenario = sj.scenario_from_dict(data)
    tuned = {"Kp": 60.0, "Ki": 5.0, "Kd": 2.0, "k": 20.0, "ksc": 2.0}
    document = json.loads(json.dumps(gains_document(scenario, tuned)))
    gains_path = tmp_path / "GAINS.json"
    gains_path.write_text(json.dumps(document))
    path = write_toml(tmp_path / "loop.toml", data)
    run = cli("simulate", path, "--gains", gains_path, "--out", tmp_path / "t.csv", "--quiet")
    assert run.returncode == 0, run.stderr
    trace = read_trace(tmp_path / "t.csv")

    loop = sj.to_control(scenario, gains=document)
    assert loop.input_labels == ["y_d"] and loop.output_labels == ["y", "u"]
    assert loop.state_labels == ["theta", "omega", "I"]
    ts = trace["t"]
    response = control.input_output_response(
        loop, ts, np.full_like(ts, 0.02), [0.1, 0.0, 0.0], **TIGHT
    )
    y, u = response.outputs
    assert np.ptp(trace["u"]) > 1.0  # the law acts
    np.testing.assert_allclose(y, trace["theta"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(u, trace["u"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(response.states[2], trace["I"], rtol=0, atol=1e-6)
    # the file and a plain mapping of the gains give the same system
    for gains in (gains_path, str(gains_path), tuned):
        other = sj.to_control(scenario, gains=gains)
        z = np.array([0.05, -0.3, 0.01])
        np.testing.assert_array_equal(other.dynamics(0.2, z, [0.0]), loop.dynamics(0.2, z, [0.0]))


def test_to_control_callbacks_are_the_plants_and_params_follow_python_control():
    plant = sj.plants.VanDerPol()
    system = sj.to_control(plant)
    assert system.input_labels == ["u", "d"] and system.output_labels == ["y"]
    assert system.params == {"a": 2.0, "mu": 3.0, "b": 1.0}
    rng = np.random.default_rng(0)
    for _ in range(5):
        t, x, u = rng.uniform(0, 3), rng.normal(size=2), rng.normal(size=2)
        for values in ({}, {"mu": 0.5, "b": 2.0}):
            p = plant.default_params()._replace(**values)
            expected = np.asarray(plant.dynamics(t, x, u[0], p, u[1]))
            rate = system.dynamics(t, x, u, params=values)
            np.testing.assert_allclose(rate, expected, rtol=1e-15, atol=1e-15)  # jit rounding
        np.testing.assert_array_equal(system.output(t, x, u), [x[0]])
    # a parameter given to to_control and one given to the simulation are the same system
    ts = np.linspace(0.0, 2.0, 21)
    runs = [
        control.input_output_response(
            sj.to_control("van_der_pol", params={"mu": 1.0}), ts, 0.0, [1.0, 0.0]
        ),
        control.input_output_response(system, ts, 0.0, [1.0, 0.0], params={"mu": 1.0}),
    ]
    np.testing.assert_array_equal(runs[0].outputs, runs[1].outputs)


# --- bad input: python-control's TypeError for keywords, one ConfigError line otherwise ----

# The functions' own arguments (to_control's and linearise's).
ARGUMENTS = {"source", "params", "gains", "x", "u", "d", "t", "coordinates"}
KEYWORD = st.from_regex(r"[a-z_][a-z0-9_]{0,12}", fullmatch=True).filter(
    lambda k: k not in {"name", "inputs", "outputs", "states"} | ARGUMENTS
)


def one_line(error):
    text = str(error.value)
    assert text and "\n" not in text
    return text


@FAMILIES
@given(keyword=KEYWORD)
def test_unknown_keywords_are_refused_as_python_control_refuses_them(keyword):
    for call in (
        lambda: sj.to_control("van_der_pol", **{keyword: 1}),
        lambda: sj.linearise("van_der_pol", [0.0, 0.0], 0.0, **{keyword: 1}),
    ):
        with pytest.raises(TypeError, match="unrecognized keyword") as error:
            call()
        assert keyword in one_line(error)


@FAMILIES
@given(
    shape=st.lists(st.integers(0, 3), max_size=3).filter(lambda s: s != [2]),
    u_shape=st.lists(st.integers(0, 3), max_size=2).filter(lambda s: s not in ([], [1])),
)
def test_a_state_or_input_of_the_wrong_shape_is_one_line(shape, u_shape):
    with pytest.raises(sj.ConfigError) as error:
        sj.linearise("inverted_pendulum", np.zeros(shape), 0.0)
    assert f"x (theta, omega) has shape {tuple(shape)}; expected (2,)" in one_line(error)
    with pytest.raises(sj.ConfigError) as error:
        sj.linearise("inverted_pendulum", [0.0, 0.0], np.zeros(u_shape))
    assert f"u has shape {tuple(u_shape)}; expected (1,)" in one_line(error)


@FAMILIES
@given(
    x=st.one_of(
        st.tuples(st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(-1, 1)),
        st.tuples(st.text(max_size=3), st.floats(-1, 1)),
        st.just(None),
        st.dictionaries(st.text(max_size=2), st.floats(), max_size=2),
    )
)
def test_a_state_that_is_not_finite_numbers_is_one_line(x):
    with pytest.raises(sj.ConfigError) as error:
        sj.linearise("van_der_pol", x, 0.0)
    assert one_line(error).startswith("linearise: x (x1, x2)")


@FAMILIES
@given(name=st.from_regex(r"[A-Za-z_][A-Za-z0-9_ .-]{0,15}", fullmatch=True))
def test_an_unknown_plant_is_one_line_with_the_valid_names(name):
    if name in PLANTS:  # the registry's own names are valid
        return
    for call in (lambda: sj.to_control(name), lambda: sj.linearise(name, [0.0], 0.0)):
        with pytest.raises(sj.ConfigError) as error:
            call()
        text = one_line(error)
        assert "unknown plant" in text and "van_der_pol" in text


@FAMILIES
@given(
    params=st.one_of(
        st.dictionaries(
            st.text(min_size=1, max_size=4).filter(lambda k: k not in ("a", "mu", "b")),
            st.floats(-1, 1),
            min_size=1,
            max_size=2,
        ),
        st.dictionaries(
            st.sampled_from(["a", "mu", "b"]),
            st.one_of(st.sampled_from([math.nan, math.inf, 1e300]), st.text(max_size=2)),
            min_size=1,
        ),
        st.lists(st.floats(), max_size=3),
        st.integers(),
    )
)
def test_bad_parameters_are_one_line(params):
    for call in (
        lambda: sj.to_control("van_der_pol", params),
        lambda: sj.linearise("van_der_pol", [0.0, 0.0], 0.0, params),
    ):
        with pytest.raises(sj.ConfigError) as error:
            call()
        assert "parameter" in one_line(error)


@FAMILIES
@given(
    source=st.one_of(st.integers(), st.floats(), st.none(), st.lists(st.integers(), max_size=2)),
    names=st.dictionaries(
        st.sampled_from(["inputs", "outputs", "states", "name"]),
        st.one_of(st.integers(), st.lists(st.text(max_size=2), min_size=3, max_size=4)),
        min_size=1,
    ),
)
def test_a_bad_source_or_signal_names_are_one_line(source, names):
    with pytest.raises(sj.ConfigError) as error:
        sj.to_control(source)
    assert "expected a Scenario, an smcjax.plants.AbstractPlant or a plant name" in one_line(error)
    with pytest.raises(sj.ConfigError) as error:
        sj.to_control("van_der_pol", **names)
    one_line(error)


def test_gains_with_a_plant_or_for_another_controller_are_one_line(tmp_path):
    scenario = sj.load_scenario(EXAMPLES / "van_der_pol_tracking.toml")
    gains = dict(scenario.controller.gains)
    with pytest.raises(sj.ConfigError, match="a closed loop needs a scenario") as error:
        sj.to_control("van_der_pol", gains=gains)
    one_line(error)
    cases = [
        ({**gains, "extra": 1.0}, "unknown gains extra"),
        ({k: v for k, v in gains.items() if k != "k"}, "missing gains k"),
        ({**gains, "k": -1.0}, "gain k"),
        ({"schema": "smcjax.gains/0", "gains": gains}, "expected 'smcjax.gains/1'"),
        (
            {"schema": "smcjax.gains/1", "controller": "pi_smc", "gains": gains},
            "the gains file is for controller 'pi_smc'",
        ),
        (tmp_path / "missing.json", "missing.json"),
        (3.0, "gains must be a GAINS document"),
    ]
    for bad, message in cases:
        with pytest.raises(sj.ConfigError, match=message) as error:
            sj.to_control(scenario, gains=bad)
        one_line(error)
    with pytest.raises(sj.ConfigError, match="unknown linearise coordinates 'level'"):
        sj.linearise(scenario, [0.0, 0.0], 0.0, coordinates="level")


def test_a_missing_python_control_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control fails
    for call in (
        lambda: sj.to_control("van_der_pol"),
        lambda: sj.linearise("van_der_pol", [0, 0], 0),
    ):
        with pytest.raises(sj.ConfigError, match=r"install smcjax\[control\]") as error:
            call()
        one_line(error)


def test_python_control_is_imported_only_inside_functions():
    # ``import smcjax`` and every module of it load without python-control: the one import
    # of it is inside a function (the optional extra).
    found = []
    for path in (ROOT / "src" / "smcjax").rglob("*.py"):
        tree = ast.parse(path.read_text())
        functions = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]
        inside = {id(n) for f in functions for n in ast.walk(f)}
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            if any(n == "control" or n.startswith("control.") for n in names):
                found.append((path.name, id(node) in inside))
    assert found == [("python_control.py", True)]


# --- the documentation's example runs and says what it prints -----------------------------


def test_the_documentation_examples_run_and_say_what_they_compute(tmp_path, monkeypatch):
    # docs/python-control.md's code blocks, in order, in one namespace, from a folder with
    # the examples (the phase portrait writes portrait.png there)
    (tmp_path / "examples").symlink_to(EXAMPLES)
    monkeypatch.chdir(tmp_path)
    page = (ROOT / "docs" / "python-control.md").read_text()
    blocks = [block.split("```")[0] for block in page.split("```python\n")[1:]]
    assert len(blocks) >= 4
    namespace = {}
    for block in blocks:
        exec(compile(block, "docs/python-control.md", "exec"), namespace)
    assert (tmp_path / "portrait.png").read_bytes()[:4] == b"\x89PNG"
    # the margins against the loop (k/phi) |b| (s + c) / (s^2 - a) by hand: its gain may
    # fall to a / (K |b| c), K = k / phi, and its poles are the roots of
    # s^2 + K |b| s + K |b| c - a
    p = sj.plants.PendulumParams()
    D0 = (p.M + p.m) * (p.I + p.m * p.l**2) - (p.m * p.l) ** 2
    a, b = (p.M + p.m) * p.m * p.g * p.l / D0, p.m * p.l / D0
    c, K = namespace["c"], namespace["k"] / namespace["phi"]
    assert c == pytest.approx(5.0, rel=1e-12)
    assert namespace["gm"] == pytest.approx(a / (K * b * c), rel=1e-9)
    assert namespace["wcg"] == 0.0
    poles = np.sort(control.poles(namespace["closed"]).real)
    np.testing.assert_allclose(poles, np.sort(np.roots([1.0, K * b, K * b * c - a]).real))
    assert namespace["closed_loop"].state_labels == ["theta", "omega", "I"]
