"""The gain rules of the laws beyond the thesis and the sign-type laws' ``discretisation``
(docs/derivations.md, "Adaptive, convergence-time, integral and discrete SMC"), checked at
load: every violation is one ConfigError line naming the gain and its range (hypothesis
families), exit 2 from the command line. JAX-free, like the schema."""

import copy
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax import ConfigError
from smcjax._spec.registry import CONTROLLERS
from smcjax._spec.schema import scenario_from_dict

GAINS = {
    "adaptive_smc": {"lam": 10.0, "kbar": 1000.0, "eps": 0.05, "mu": 0.5},
    "adaptive_super_twisting": {
        "lam": 10.0,
        "omega": 20.0,
        "eps": 1.0,
        "mu": 0.01,
        "alpha_m": 1.0,
    },
    "fixed_time": {"lam": 2.0, "k1": 5.0, "k2": 5.0, "p": 0.5, "q": 1.5},
    "predefined_time": {"lam": 2.0, "Tc": 0.5, "p": 0.5},
    "fast_terminal": {"beta": 5.0, "gamma": 1.5, "c": 1.0, "rho": 2.0, "k": 20.0, "eps": 0.01},
    "integral_smc": {"Kp": 25.0, "Kd": 10.0, "k": 20.0},
    "discrete_smc": {"lam": 2.0, "q": 4.0, "eps": 5.0},
}
ROOT = Path(__file__).resolve().parents[2]
SAMPLED = {"mode": "sampled", "sample_time": 0.05}


def document(name, gains=None, simulation=None, **controller):
    sampled = name == "discrete_smc" or controller.get("discretisation") == "implicit"
    return {
        "plant": {"name": "van_der_pol"},
        "controller": {"name": name, "gains": dict(gains or GAINS[name]), **controller},
        "simulation": {
            "t1": 1.0,
            "dt": 0.05,
            **(SAMPLED if sampled else {}),
            **(simulation or {}),
        },
    }


def refused(data) -> str:
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("name", sorted(GAINS))
def test_the_stated_gains_are_accepted(name):
    scenario = scenario_from_dict(document(name))
    assert scenario.controller.gains == GAINS[name]


# Each law's rules: (gain, values >= 0 that break it, the message's range); a negative value
# is refused by the rule on every gain, >= 0.
FINITE = {"allow_nan": False, "allow_infinity": False}
RULES = [
    (
        "fixed_time",
        "p",
        st.one_of(st.just(0.0), st.floats(1.0, 1e9)),
        "(0, 1)",
    ),
    ("fixed_time", "q", st.floats(0.0, 1.0), "(1, inf)"),
    ("predefined_time", "p", st.floats(1.0, 1e9), "(0, 1)"),
    ("fast_terminal", "gamma", st.one_of(st.floats(0.0, 1.0), st.floats(2.0, 1e9)), "(1, 2)"),
    ("fast_terminal", "rho", st.floats(0.0, 1.0), "(1, inf)"),
    # Gao's 0 < q T < 1 at T = 0.05 s.
    ("discrete_smc", "q", st.floats(20.0, 1e9), "(0, 20) at sample_time 0.05 s"),
]


@pytest.mark.parametrize(("name", "gain", "values", "expected"), RULES)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_gains_outside_their_interval_are_refused(name, gain, values, expected, data):
    value = data.draw(values)
    message = refused(document(name, {**GAINS[name], gain: value}))
    assert f"gain {gain}" in message and expected in message


POSITIVE = [(name, gain) for name in GAINS for gain in CONTROLLERS[name].positive_gains]


@pytest.mark.parametrize(("name", "gain"), POSITIVE)
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=st.floats(max_value=0.0, **FINITE))
def test_positive_gains_are_refused_at_or_below_zero(name, gain, value):
    message = refused(document(name, {**GAINS[name], gain: value}))
    assert f"gain {gain} must be > 0 for {name}" in message


@pytest.mark.parametrize(
    ("name", "gain", "bounds", "expected"),
    [
        ("fixed_time", "p", [0.5, 1.5], "(0, 1)"),
        ("fixed_time", "q", [0.5, 2.0], "(1, inf)"),
        ("fast_terminal", "rho", [1.0, 3.0], "(1, inf)"),
        ("discrete_smc", "q", [1.0, 25.0], "(0, 20) at sample_time 0.05 s"),
    ],
)
def test_tuning_boxes_stay_inside_the_intervals(name, gain, bounds, expected):
    data = document(name)
    data["tuning"] = {"bounds": {gain: bounds}}
    message = refused(data)
    assert f"tuning.bounds.{gain}" in message and expected in message


# --- discretisation ------------------------------------------------------------------------
SIGN_TYPE = sorted(n for n, info in CONTROLLERS.items() if "discretisation" in info.settings)


def test_the_sign_type_laws_have_the_setting():
    assert SIGN_TYPE == sorted(
        [
            "adaptive_smc",
            "discrete_smc",
            "fast_terminal",
            "fixed_time",
            "integral_smc",
            "pi_smc",
            "pid_smc",
            "pid_smc_eq",
            "predefined_time",
            "smc",
            "terminal",
        ]
    )


SMC = {"lam": 2.0, "k": 1.0, "eps": 5.0}


def test_implicit_is_accepted_sampled_with_sign_and_written():
    scenario = scenario_from_dict(
        document("smc", SMC, switching="sign", discretisation="implicit")
    )
    assert scenario.controller.settings["discretisation"] == "implicit"
    assert scenario.to_dict()["controller"]["discretisation"] == "implicit"
    assert scenario.controller.needs_sample_time
    again = scenario_from_dict(copy.deepcopy(scenario.to_dict()))
    assert again.to_dict() == scenario.to_dict()


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (
            document("smc", SMC, switching="sat", discretisation="implicit"),
            "needs switching 'sign', got 'sat'",
        ),
        (
            document(
                "smc", SMC, {"mode": "continuous"}, switching="sign", discretisation="implicit"
            ),
            "needs simulation.mode 'sampled'",
        ),
        (document("discrete_smc", simulation={"mode": "continuous"}), "is a discrete-time law"),
        (
            document(
                "super_twisting", {"lam": 1.0, "k1": 1.0, "k2": 1.0}, discretisation="implicit"
            ),
            "[controller] discretisation is a setting of",
        ),
    ],
)
def test_combinations_that_cannot_work_are_refused(data, expected):
    assert expected in refused(data)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    value=st.one_of(
        st.text(max_size=12).filter(lambda v: v not in ("explicit", "implicit")),
        st.integers(),
        st.floats(),
        st.booleans(),
        st.lists(st.integers(), max_size=2),
    )
)
def test_unknown_discretisations_are_one_line(value):
    message = refused(document("smc", SMC, switching="sign", discretisation=value))
    assert message.startswith("unknown discretisation") and "valid: explicit, implicit" in message


def test_the_tank_bridge_refuses_an_implicit_law():
    from smcjax._spec.schema import gains_document, load_scenario
    from smcjax.bridge import parse_gains

    data = load_scenario(ROOT / "examples" / "conical_tank_leak.toml").to_dict()
    data["controller"].update(switching="sign", discretisation="implicit")
    data["simulation"].update(mode="sampled", sample_time=data["simulation"]["dt"])
    scenario = scenario_from_dict(data)
    with pytest.raises(ConfigError, match="discretisation 'implicit' is not supported"):
        parse_gains(gains_document(scenario, scenario.controller.gains))


def test_the_cli_refuses_a_bad_gain_with_one_line(cli, tmp_path):
    import tomli_w

    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(document("fixed_time", {**GAINS["fixed_time"], "q": 0.9})))
    run = cli("check", path)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "gain q of fixed_time must be in (1, inf)" in run.stderr
    path.write_text(tomli_w.dumps(document("discrete_smc", {**GAINS["discrete_smc"], "q": 30.0})))
    run = cli("check", path)
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "gain q of discrete_smc must be in (0, 20) at sample_time 0.05 s" in run.stderr
