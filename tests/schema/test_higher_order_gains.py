"""The higher-order laws' conditions on their gains, checked at load: twisting's
r1 > r2 > 0 (its own rule, and at every corner of a tuning box), the quasi-continuous laws'
k > 0 and hosm's time scale lam > 0, and the relative degree each law is written for. Bad
values are one line (exit 2 through the command line), whatever the values."""

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smcjax import ConfigError
from smcjax._spec.schema import gains_document, scenario_from_dict

VDP = {
    "plant": {"name": "van_der_pol"},
    "controller": {"name": "twisting", "gains": {"r1": 40.0, "r2": 20.0}},
    "disturbance": {"kind": "sine", "amplitude": 10.0, "omega": 1.0},
    "simulation": {"t1": 1.0, "dt": 0.01},
}
MOTOR = {
    "plant": {"name": "dc_motor_lag"},
    "controller": {"name": "hosm", "gains": {"k": 400.0, "lam": 2.0}},
    "simulation": {"t1": 1.0, "dt": 0.01, "x0": [0.0, 0.0, 0.0]},
}
POSITIVE = st.floats(min_value=1e-6, max_value=1e6)
QC = {"k": 50.0}
GAINS = {
    "twisting": {"r1": 40.0, "r2": 20.0},
    "quasi_continuous": QC,
    "hosm": {"k": 50.0, "lam": 1.0},
}
OTHERS = {
    "smc": {"lam": 1.0, "k": 1.0, "eps": 1.0},
    "pid_smc": {"Kp": 1.0, "Ki": 1.0, "Kd": 1.0, "k": 1.0, "ksc": 1.0},
    "terminal": {"beta": 1.0, "gamma": 1.5, "k": 1.0, "eps": 0.0},
}


def _with_gains(data: dict, **gains) -> dict:
    controller = {**data["controller"], "gains": {**data["controller"]["gains"], **gains}}
    return {**data, "controller": controller}


def _refused(data: dict, match: str) -> str:
    with pytest.raises(ConfigError, match=match) as err:
        scenario_from_dict(data)
    message = str(err.value)
    assert "\n" not in message
    return message


def test_the_laws_load_with_their_defaults():
    """twisting and quasi_continuous on Van der Pol, hosm on the lagged motor (and on
    Van der Pol, relative degree 2); twisting defaults to the exact algorithm, sign."""
    assert scenario_from_dict(VDP).controller.switching == "sign"
    qc = scenario_from_dict({**VDP, "controller": {"name": "quasi_continuous", "gains": QC}})
    assert qc.controller.gains == {"k": 50.0}
    assert scenario_from_dict(MOTOR).plant.info.relative_degree == 3
    on_vdp = {**VDP, "controller": {"name": "hosm", "gains": {"k": 50.0, "lam": 1.0}}}
    assert scenario_from_dict(on_vdp).controller.name == "hosm"


@settings(max_examples=40, deadline=None)
@given(POSITIVE, st.floats(min_value=1.0, max_value=1e3))
def test_twisting_refuses_r1_not_above_r2(r2, factor):
    r1 = r2 / factor  # r1 <= r2
    message = _refused(_with_gains(VDP, r1=r1, r2=r2), "twisting needs r1 > r2 > 0")
    assert f"r2 = {r2:g}" in message


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from([(law, gain) for law, gains in GAINS.items() for gain in gains]),
    st.one_of(st.just(0.0), st.just(-0.0), st.floats(max_value=-1e-300, min_value=-1e300)),
)
def test_each_laws_gains_must_be_positive(law_gain, value):
    law, gain = law_gain
    data = {**VDP, "controller": {"name": law, "gains": {**GAINS[law], gain: value}}}
    _refused(data, f"gain {gain} must be > 0 for {law}")


@settings(max_examples=30, deadline=None)
@given(st.floats(min_value=1.0, max_value=100.0), st.floats(min_value=0.0, max_value=50.0))
def test_a_twisting_tuning_box_must_keep_r1_above_r2(r1_low, overlap):
    """The rule holds at every corner of the box, or the scenario is refused: a tuned
    particle could otherwise land outside it (and the GAINS file written would be refused)."""
    box = {"r1": [r1_low, r1_low + 100.0], "r2": [0.5, r1_low + overlap]}
    data = {**VDP, "tuning": {"bounds": box}}
    message = _refused(data, "tuning.bounds leave the gain rule of twisting")
    assert "twisting needs r1 > r2 > 0" in message
    inside = {**VDP, "tuning": {"bounds": {"r1": [r1_low, 200.0], "r2": [0.5, 0.9 * r1_low]}}}
    assert scenario_from_dict(inside).tuning.bounds["r2"] == (0.5, 0.9 * r1_low)
    # A box over r2 alone is checked against the scenario's r1.
    only_r2 = {**VDP, "tuning": {"bounds": {"r2": [1.0, 45.0]}}}
    _refused(only_r2, "r1 = 40, r2 = 45")


@pytest.mark.parametrize("law", ["smc", "pid_smc", "twisting", "quasi_continuous", "terminal"])
def test_a_relative_degree_3_plant_takes_hosm(law):
    gains = {**GAINS, **OTHERS}[law]
    data = {**MOTOR, "controller": {"name": law, "gains": gains}}
    _refused(data, r"dc_motor_lag has relative degree 3 \(use 'hosm'\)")


def test_the_command_line_refuses_the_gain_rules_with_one_line(tmp_path, cli):
    """``check`` of a scenario and of a GAINS file each exit 2 with one line."""
    scenario = tmp_path / "twisting.toml"
    scenario.write_text(
        '[plant]\nname = "van_der_pol"\n[controller]\nname = "twisting"\n'
        "gains = { r1 = 10.0, r2 = 20.0 }\n[simulation]\nt1 = 1.0\ndt = 0.01\n"
    )
    done = cli("check", scenario)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0
    assert "twisting needs r1 > r2 > 0, got r1 = 10, r2 = 20" in done.stderr
    good = tmp_path / "good.toml"
    good.write_text(scenario.read_text().replace("r1 = 10.0", "r1 = 40.0"))
    document = gains_document(scenario_from_dict(VDP), {"r1": 40.0, "r2": 20.0})
    document["gains"] = {"r1": 5.0, "r2": 20.0}
    gains = tmp_path / "GAINS.json"
    gains.write_text(json.dumps(document))
    done = cli("check", good, gains)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().count("\n") == 0
    assert "twisting needs r1 > r2 > 0" in done.stderr
