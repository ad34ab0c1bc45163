"""The registry: each built-in's facts written once, each plant's and law's own rules in its
entry, and a plant that is one file plus one entry (the double integrator)."""

import keyword
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._spec.registry import CONTROLLERS, PLANTS, parameter_record

BASE = {
    "plant": {"name": "van_der_pol"},
    "controller": {"name": "pid_smc", "gains": dict(CONTROLLERS["pid_smc"].default_gains)},
    "simulation": {"t1": 1.0, "dt": 0.01},
}
TANK = {
    "plant": {"name": "conical_tank"},
    "controller": {"name": "pi_smc", "gains": dict(CONTROLLERS["pi_smc"].default_gains)},
    "reference": {"kind": "constant", "value": 2.0},
    "simulation": {"t1": 1.0, "dt": 0.01},
}


def _with(data, table, **values):
    return {**data, table: {**data[table], **values}}


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_a_built_in_plant_takes_its_facts_from_its_entry(name):
    info = PLANTS[name]
    plant = info.build()
    assert (plant.name, plant.state_names, plant.relative_degree, plant.input_sign) == (
        info.class_attributes()
    )
    assert plant.default_params() == info.params() and plant.default_x0() == info.x0


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_a_built_in_law_takes_its_facts_from_its_entry(name):
    info = CONTROLLERS[name]
    cls = info.load()
    assert (cls.name, cls.gain_names, cls.positive_gains, cls.relative_degrees) == (
        info.class_attributes()[:4]
    )
    assert cls.default_gains == dict(info.default_gains)
    assert cls().switching == info.switching  # the class default and the scenario default


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (_with(BASE, "plant", motor=True), "[plant] motor is a setting of cart_pole only"),
        (
            _with(BASE, "controller", blend=0.5),
            "[controller] blend is a setting of pi_2smc_pd only",
        ),
        (
            _with(
                BASE,
                "controller",
                name="pi_2smc_pd",
                gains=dict(CONTROLLERS["pi_2smc_pd"].default_gains),
                blend=1.5,
            ),
            "controller.blend must be in [0, 1], got 1.5",
        ),
        (
            {**BASE, "plant": {"name": "cart_pole", "motor": 1}},
            "[plant] motor must be bool (False by default)",
        ),
        (
            _with(TANK, "controller", name="pid", gains={"Kp": 1.0, "Ki": 1.0, "Kd": 1.0}),
            "pid on a plant of relative degree 1 needs Kd = 0",
        ),
        (
            _with(TANK, "simulation", x0=[80.0]),
            "the tank's initial level 80.0 cm must be in [0, 70.0] cm",
        ),
        (_with(TANK, "reference", value=30.0), "tank set-point 30 cm cannot be held"),
    ],
)
def test_each_entry_s_own_rules_are_one_line(data, message):
    with pytest.raises(sj.ConfigError) as caught:
        sj.scenario_from_dict(data)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_the_super_twisting_algorithm_defaults_to_the_sign_function():
    """With ``sat`` it is not the algorithm: u continuous needs sign inside v' = -k2 sign(s)."""
    data = {
        **BASE,
        "controller": {"name": "super_twisting", "gains": {"lam": 10.0, "k1": 8.0, "k2": 20.0}},
    }
    assert sj.scenario_from_dict(data).controller.switching == "sign"
    smoothed = _with(data, "controller", switching="sat")
    assert sj.scenario_from_dict(smoothed).controller.switching == "sat"


FIELD_NAMES = st.from_regex(r"[a-z][a-z0-9_]{0,5}", fullmatch=True).filter(
    lambda name: not keyword.iskeyword(name)
)


@given(st.dictionaries(FIELD_NAMES, st.floats(-1e6, 1e6)))
def test_a_parameter_record_has_the_defaults_it_was_given(defaults):
    record = parameter_record("P", defaults)
    assert record()._fields == tuple(defaults)
    assert record()._asdict() == {k: float(v) for k, v in defaults.items()}


@settings(max_examples=15, deadline=None)
@given(
    st.floats(-5.0, 5.0),
    st.floats(-5.0, 5.0),
    st.floats(-3.0, 3.0),
    st.floats(0.5, 4.0),
)
def test_the_double_integrator_is_exact_under_rk4(y0, v0, d, m):
    """No control, a constant disturbance: y = y0 + v0 t + d t^2 / 2 whatever m, and RK4 is
    exact on a polynomial of degree 2, so the rollout matches to rounding."""
    data = {
        "plant": {"name": "double_integrator", "params": {"m": m}},
        "controller": {"name": "none"},
        "disturbance": {"kind": "constant", "value": d},
        "simulation": {"t1": 1.0, "dt": 0.05, "x0": [y0, v0]},
    }
    system, params, x0, config = sj.build_closed_loop(sj.scenario_from_dict(data))
    sol = sj.simulate(system, {}, params, x0, config)
    t = np.asarray(sol.ts)
    expected = y0 + v0 * t + 0.5 * d * t**2
    np.testing.assert_allclose(np.asarray(sol.states)[:, 0], expected, rtol=0, atol=1e-12)


def test_the_double_integrator_is_tuned_like_any_plant():
    """One file and one entry: the plant reaches the tuner through its scenario name."""
    data = {
        "plant": {"name": "double_integrator"},
        "controller": {"name": "smc", "gains": {"lam": 2.0, "k": 1.0, "eps": 0.1}},
        "simulation": {"t1": 2.0, "dt": 0.01},
        "tuning": {"bounds": {"lam": [0.5, 20.0], "k": [0.1, 20.0]}},
    }
    scenario = sj.scenario_from_dict(data)
    start = float(sj.swarm_cost(scenario)(np.array([[2.0, 1.0]]))[0])
    result = sj.tune(scenario, particles=10, subswarms=2, iterations=5, seed=0)
    assert math.isfinite(result.cost) and result.cost < start


def test_a_plant_of_several_outputs_needs_a_multi_channel_law():
    """The plumbing declares outputs per channel; the laws here are single-output and say so."""
    import smcjax as sj
    from smcjax._spec.schema import scenario_from_dict
    from smcjax.plants import DoubleIntegrator

    class TwoOutputs(DoubleIntegrator):
        name = "two_outputs"
        output_names = ("y", "v")

    from smcjax._spec import registry

    info = sj.register_plant(TwoOutputs())
    try:
        assert info.outputs == ("y", "v") and info.relative_degrees == (2, 2)
        assert TwoOutputs().relative_degrees == (2, 2)
        document = {
            "plant": {"name": "two_outputs"},
            "controller": {"name": "smc", "gains": {"lam": 1.0, "k": 1.0, "eps": 1.0}},
            "simulation": {"t1": 1.0, "dt": 0.01},
        }
        with pytest.raises(sj.ConfigError, match="is single-output; two_outputs has 2 outputs"):
            scenario_from_dict(document)
    finally:  # the registry is the process's: leave it as the other tests expect it
        registry._USER["plant"].pop("two_outputs")
