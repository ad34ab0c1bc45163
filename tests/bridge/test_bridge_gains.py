"""Loading GAINS.json: what is accepted, the defaults, and every refusal (API and CLI)."""

from __future__ import annotations

import json
import math

import pytest
from tank_helpers import assert_one_error_line, cli, gains_document

from smcjax._spec.errors import ConfigError
from smcjax.bridge import (
    PiSmcGains,
    Reference,
    TankParams,
    check_setpoint,
    load_gains,
    parse_gains,
)


def test_a_tune_file_loads_with_its_scenario(gains_file):
    config = load_gains(gains_file())
    assert config.gains == PiSmcGains(Kp=10.0, Ki=2.0, k=5.0, ksc=1.5)
    assert config.plant.F_in_max == pytest.approx(416.6667)
    assert config.settings.switching == "sat" and config.settings.boundary == 0.5
    assert config.reference == Reference.constant(30.0)
    assert config.simulation.sample_time == 0.1 and config.simulation.substeps == 10
    assert config.simulation.x0 == 10.0
    assert config.metadata["algorithm"] == "mpso"


def test_missing_params_and_sections_take_the_documented_defaults():
    config = parse_gains(
        {
            "schema": "smcjax.gains/1",
            "controller": "pi_smc",
            "gains": {"Kp": 105, "Ki": 4.2, "k": 35, "ksc": 1.5},
            "scenario": {"plant": {"name": "conical_tank", "params": {"H": 80.0}}},
        }
    )
    assert config.plant == TankParams(H=80.0)
    assert config.plant.F_in_max == pytest.approx(111.111, abs=1e-3)  # 400 LPH
    assert (config.plant.R, config.plant.discharge) == (17.5, 55.0)
    assert (config.plant.leak, config.plant.leak_start) == (0.0, 0.0)
    assert config.plant.max_holdable_level == pytest.approx((111.111 / 55.0) ** 2, rel=1e-4)
    assert config.gains.Kp == 105.0 and isinstance(config.gains.Kp, float)


def test_scale_multiplies_the_parameters_as_in_the_core():
    document = gains_document()
    document["scenario"]["plant"]["scale"] = {"discharge": 1.1, "R": 0.5}
    config = parse_gains(document)
    assert config.plant.discharge == pytest.approx(60.5)
    assert config.plant.R == pytest.approx(8.75)


def test_step_reference():
    document = gains_document(reference={"kind": "step", "initial": 20, "final": 30, "time": 5})
    reference = parse_gains(document).reference
    assert reference(4.999) == (20.0, 0.0)
    assert reference(5.0) == (30.0, 0.0)
    assert reference.levels() == (20.0, 30.0)


def _document_with(change) -> dict:
    document = gains_document()
    change(document)
    return document


BAD_DOCUMENTS = {
    "other schema": (lambda d: d.update(schema="smcjax.gains/2"), "schema"),
    "no schema": (lambda d: d.pop("schema"), "schema"),
    "other plant": (lambda d: d["scenario"]["plant"].update(name="van_der_pol"), "plant"),
    "other controller": (lambda d: d.update(controller="pid_smc"), "controller"),
    "other scenario controller": (
        lambda d: d["scenario"]["controller"].update(name="pi_2smc"),
        "controller",
    ),
    "no gains": (lambda d: d.pop("gains"), "missing gains"),
    "a gain missing": (lambda d: d["gains"].pop("ksc"), "missing gains ksc"),
    "a NaN gain": (lambda d: d["gains"].update(Ki=math.nan), "Ki"),
    "an infinite gain": (lambda d: d["gains"].update(k=math.inf), "k"),
    "a string gain": (lambda d: d["gains"].update(Kp="105"), "Kp"),
    "a zero Kp": (lambda d: d["gains"].update(Kp=0.0), "Kp must be > 0"),
    "a negative gain": (lambda d: d["gains"].update(ksc=-1.0), "ksc must be >= 0"),
    "an unknown gain": (lambda d: d["gains"].update(Kd=0.8), "unknown gains Kd"),
    "an unknown parameter": (
        lambda d: d["scenario"]["plant"]["params"].update(F_in_mx=1.0),
        "F_in_mx",
    ),
    "a sine reference": (
        lambda d: d["scenario"].update(reference={"kind": "sine", "amplitude": 1.0}),
        "reference kind 'sine'",
    ),
    "unknown switching": (
        lambda d: d["scenario"]["controller"].update(switching="relay"),
        "switching",
    ),
    "Ts not a multiple of dt": (
        lambda d: d["scenario"]["simulation"].update(sample_time=0.015),
        "whole multiple",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_DOCUMENTS))
def test_bad_documents_are_refused_in_one_line(name):
    change, fragment = BAD_DOCUMENTS[name]
    with pytest.raises(ConfigError) as caught:
        parse_gains(_document_with(change), source="G.json")
    message = str(caught.value)
    assert fragment in message
    assert "\n" not in message and message.startswith("G.json: ")


def test_choices_are_named_in_the_message():
    with pytest.raises(ConfigError, match="valid: conical_tank"):
        parse_gains(_document_with(BAD_DOCUMENTS["other plant"][0]))
    with pytest.raises(ConfigError, match="valid: pi_smc"):
        parse_gains(_document_with(BAD_DOCUMENTS["other controller"][0]))
    with pytest.raises(ConfigError, match="Kp, Ki, k, ksc"):
        parse_gains(_document_with(BAD_DOCUMENTS["a NaN gain"][0]))


def test_not_json_and_missing_file(tmp_path):
    path = tmp_path / "G.json"
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="not a JSON file"):
        load_gains(path)
    with pytest.raises(ConfigError, match="no such gains file"):
        load_gains(tmp_path / "absent.json")


def test_setpoints_outside_the_reachable_range_are_refused_with_the_limit():
    rig = TankParams(F_in_max=416.6667)
    assert check_setpoint(30, rig) == 30.0
    limit = (416.6667 / 55.0) ** 2
    with pytest.raises(ConfigError, match=f"{limit:.4g} cm"):
        check_setpoint(60.0, rig)
    with pytest.raises(ConfigError, match="below 0 cm, an empty tank"):
        check_setpoint(-1.0, rig)
    with pytest.raises(ConfigError, match="above the tank's height"):
        check_setpoint(71.0, TankParams(F_in_max=1e6))
    # Table 5.1's 400 LPH holds only 4.08 cm.
    with pytest.raises(ConfigError, match="4.081 cm"):
        check_setpoint(30.0, TankParams())


# ----------------------------------------------------------------------- through the CLI
def _write(tmp_path, name, content) -> str:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(path)


CLI_CASES = {
    "not json": ("{not json", [], "not a JSON file"),
    "other schema": (_document_with(BAD_DOCUMENTS["other schema"][0]), [], "schema"),
    "other plant": (_document_with(BAD_DOCUMENTS["other plant"][0]), [], "conical_tank"),
    "other controller": (_document_with(BAD_DOCUMENTS["other controller"][0]), [], "pi_smc"),
    "missing gains": (_document_with(BAD_DOCUMENTS["no gains"][0]), [], "missing gains"),
    "a gain missing": (_document_with(BAD_DOCUMENTS["a gain missing"][0]), [], "ksc"),
    "a NaN gain": (_document_with(BAD_DOCUMENTS["a NaN gain"][0]), [], "not finite"),
    "an infinite gain": (_document_with(BAD_DOCUMENTS["an infinite gain"][0]), [], "not finite"),
    "unreachable --setpoint": (gains_document(), ["--setpoint", "60"], "57.39 cm"),
    "negative --setpoint": (gains_document(), ["--setpoint", "-2"], "below 0 cm, an empty tank"),
    "unreachable file reference": (
        gains_document(params={"F_in_max": 111.111}),
        [],
        "4.081 cm",
    ),
    "bad --io": (gains_document(), ["--io", "serial:/dev/ttyS0"], "valid: sim, modbus://"),
    "bad --fault": (gains_document(), ["--fault", "valve@3"], "valid: sensor, inflow, io"),
}


@pytest.mark.parametrize("name", sorted(CLI_CASES))
def test_bad_input_through_the_cli_exits_2_with_one_line(name, tmp_path):
    content, extra, fragment = CLI_CASES[name]
    gains = _write(tmp_path, "GAINS.json", content)
    log = tmp_path / "run.csv"
    done = cli("tank", "run", "--gains", gains, "--log", log, "--duration", "1", *extra)
    line = assert_one_error_line(done, fragment)
    assert line.startswith("smcjax: error: ")
    assert not log.exists()


def test_missing_gains_file_through_the_cli(tmp_path):
    done = cli("tank", "run", "--gains", tmp_path / "nope.json", "--log", tmp_path / "r.csv")
    assert assert_one_error_line(done, "no such").startswith("smcjax: error: ")
