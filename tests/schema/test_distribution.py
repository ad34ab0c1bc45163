"""``[robust] distribution`` in the schema: what is accepted and round-trips, and families of
bad input (names, kinds, widths) refused in one line naming the valid choices (hypothesis)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax import ConfigError
from smcjax._spec.schema import DISTRIBUTION_KINDS, scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = tomllib.loads((ROOT / "examples" / "pendulum_stabilisation.toml").read_text())
QUICK = settings(max_examples=100, deadline=None, suppress_health_check=list(HealthCheck))
PARAMETERS = scenario_from_dict(PENDULUM).plant.parameters()._fields


def _with(robust) -> dict:
    return {**PENDULUM, "robust": robust}


def test_a_distribution_parses_in_parameter_order_and_round_trips():
    table = {"l": {"kind": "uniform", "rel": 0.1}, "m": {"kind": "normal", "std": 0.05}}
    scenario = scenario_from_dict(_with({"distribution": table}))
    resolved = scenario.robust["distribution"]
    assert list(resolved) == [n for n in PARAMETERS if n in table]
    assert resolved == table
    assert scenario_from_dict(scenario.to_dict()).robust == scenario.robust


def test_a_distribution_sits_beside_the_box():
    table = {"vary": {"m": 0.1}, "distribution": {"m": {"kind": "normal", "std": 0.05}}}
    robust = scenario_from_dict(_with(table)).robust
    assert robust["vary"] == {"m": 0.1} and robust["method"] == "corners"
    assert robust["distribution"] == {"m": {"kind": "normal", "std": 0.05}}
    assert "distribution" not in scenario_from_dict(_with({"vary": {"m": 0.1}})).robust


def _one_line(robust) -> str:
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(_with(robust))
    message = str(err.value)
    assert "\n" not in message and len(message) < 400
    return message


@QUICK
@given(st.text(min_size=1, max_size=12).filter(lambda n: n not in PARAMETERS))
def test_unknown_parameters_name_the_valid_ones(name):
    message = _one_line({"distribution": {name: {"kind": "normal", "std": 0.05}}})
    assert "in [robust] distribution; valid: " + ", ".join(PARAMETERS) in message


@QUICK
@given(
    st.sampled_from(PARAMETERS), st.text(max_size=10).filter(lambda k: k not in DISTRIBUTION_KINDS)
)
def test_unknown_kinds_name_the_valid_ones(name, kind):
    message = _one_line({"distribution": {name: {"kind": kind, "std": 0.05}}})
    assert f"robust.distribution.{name} kind" in message
    assert "valid: " + ", ".join(DISTRIBUTION_KINDS) in message


BAD_WIDTHS = st.one_of(
    st.floats(max_value=0.0),
    st.floats(min_value=1.0),
    st.sampled_from([math.nan, math.inf, -math.inf]),
    st.integers(),
    st.text(max_size=5),
    st.booleans(),
    st.lists(st.floats(0.1, 0.5), max_size=2),
)


@QUICK
@given(st.sampled_from(PARAMETERS), st.sampled_from(sorted(DISTRIBUTION_KINDS)), BAD_WIDTHS)
def test_bad_widths_name_the_setting(name, kind, width):
    setting = DISTRIBUTION_KINDS[kind]
    message = _one_line({"distribution": {name: {"kind": kind, setting: width}}})
    assert f"robust.distribution.{name}.{setting}" in message


@QUICK
@given(
    st.sampled_from(PARAMETERS),
    st.sampled_from(sorted(DISTRIBUTION_KINDS)),
    st.text(min_size=1, max_size=8).filter(lambda k: k not in ("kind", "std", "rel")),
)
def test_settings_of_another_kind_or_unknown_keys_are_refused(name, kind, key):
    setting = DISTRIBUTION_KINDS[kind]
    other = next(v for v in DISTRIBUTION_KINDS.values() if v != setting)
    for entry in ({"kind": kind, other: 0.1}, {"kind": kind, setting: 0.1, key: 1}):
        message = _one_line({"distribution": {name: entry}})
        assert f"robust.distribution.{name}" in message


@QUICK
@given(
    st.one_of(
        st.lists(st.integers(), max_size=2),
        st.text(max_size=5),
        st.floats(),
        st.just({}),
        st.dictionaries(
            st.sampled_from(PARAMETERS), st.one_of(st.floats(), st.text()), min_size=1
        ),
        st.dictionaries(st.sampled_from(PARAMETERS), st.just({"std": 0.1}), min_size=1),
    )
)
def test_a_distribution_must_be_a_table_of_tables_with_a_kind(value):
    message = _one_line({"distribution": value})
    assert "distribution" in message and ("kind" in message or "table" in message)


def test_a_bad_distribution_is_exit_2_on_the_command_line(cli, tmp_path):
    text = (ROOT / "examples" / "pendulum_stabilisation.toml").read_text()
    for table, expected in (
        (
            "{ mass = { kind = 'normal', std = 0.1 } }",
            "unknown inverted_pendulum parameter 'mass'",
        ),
        ("{ m = { kind = 'lognormal', std = 0.1 } }", "valid: normal, uniform"),
        (
            "{ m = { kind = 'uniform', rel = 1.5 } }",
            "robust.distribution.m.rel must be a fraction",
        ),
    ):
        path = tmp_path / "bad.toml"
        path.write_text(text + f"\n[robust]\ndistribution = {table}\n")
        run = cli("check", path)
        assert run.returncode == 2 and run.stdout == ""
        assert run.stderr.count("\n") == 1 and expected in run.stderr


def test_check_reports_the_distribution_and_a_table_without_a_grid(cli, tmp_path):
    text = (ROOT / "examples" / "pendulum_stabilisation.toml").read_text()
    path = tmp_path / "d.toml"
    path.write_text(text + "\n[robust]\ndistribution = { m = { kind = 'normal', std = 0.05 } }\n")
    run = cli("check", path)
    assert run.returncode == 0, run.stderr
    assert "robust       no tuning grid; distribution m normal(std 5 %)" in run.stdout
    run = cli("check", path, "--json")
    robust = json.loads(run.stdout)["robust"]
    assert robust["scenarios"] == 0
    assert robust["distribution"] == {"m": {"kind": "normal", "std": 0.05}}


def test_a_robust_tune_needs_a_grid_not_only_a_distribution(cli, tmp_path):
    text = (ROOT / "examples" / "pendulum_stabilisation.toml").read_text()
    path = tmp_path / "d.toml"
    path.write_text(text + "\n[robust]\ndistribution = { m = { kind = 'uniform', rel = 0.1 } }\n")
    run = cli("tune", path, "--robust", "--out", tmp_path / "g.json", "--quiet")
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "a robust tune needs a grid: add vary" in run.stderr
