"""``[tuning] constraints`` in the schema: what is accepted, families of bad input refused in
one line (hypothesis), the JAX-free report and the GAINS document's ``feasible`` field."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax import ConfigError
from smcjax._spec.schema import (
    CONSTRAINT_METRICS,
    check_gains_envelope,
    constraint_report,
    gains_document,
    infeasible_note,
    parse_constraints,
    scenario_from_dict,
)
from smcjax._spec.schema.constraints import EVENT_TIMES, violation

ROOT = Path(__file__).resolve().parents[2]
VDP = tomllib.loads((ROOT / "examples" / "van_der_pol_tracking.toml").read_text())
QUICK = settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))


def _with_constraints(constraints) -> dict:
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in VDP.items()}
    data["tuning"] = {**VDP["tuning"], "constraints": constraints}
    return data


def test_constraint_metrics_are_the_metrics_better_when_smaller():
    from smcjax._sim.metrics import METRIC_NAMES

    assert set(CONSTRAINT_METRICS) == set(METRIC_NAMES) - {"min_abs_g", "lyapunov_fraction"}
    assert set(EVENT_TIMES) <= set(CONSTRAINT_METRICS)


def test_constraints_parse_in_metric_order_and_round_trip():
    scenario = scenario_from_dict(_with_constraints({"max_abs_u": 30, "settling_time": 2.0}))
    assert list(scenario.tuning.constraints.items()) == [
        ("settling_time", 2.0),
        ("max_abs_u", 30.0),
    ]
    data = scenario.to_dict()
    assert data["tuning"]["constraints"] == {"settling_time": 2.0, "max_abs_u": 30.0}
    assert scenario_from_dict(data).tuning == scenario.tuning


def test_an_unconstrained_scenario_writes_no_constraints_key():
    assert "constraints" not in scenario_from_dict(VDP).to_dict()["tuning"]


@QUICK
@given(
    st.dictionaries(
        st.text(min_size=1, max_size=12).filter(lambda n: n not in CONSTRAINT_METRICS),
        st.floats(0.1, 10.0),
        min_size=1,
        max_size=3,
    )
)
def test_unknown_metric_names_are_one_line_naming_the_valid_ones(table):
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(_with_constraints({"max_abs_u": 30.0, **table}))
    message = str(err.value)
    assert "\n" not in message and "unknown constraint metric" in message
    assert "valid: " + ", ".join(CONSTRAINT_METRICS) in message


BAD_BOUNDS = st.one_of(
    st.floats(max_value=0.0),  # zero, negative, -inf
    st.sampled_from([math.inf, math.nan, -math.inf, 1e101, -0.0]),
    st.integers(max_value=0),
    st.integers(min_value=10**101, max_value=10**400),
    st.text(max_size=8),
    st.booleans(),
    st.none(),
    st.lists(st.floats(0.1, 1.0), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@QUICK
@given(st.sampled_from(CONSTRAINT_METRICS), BAD_BOUNDS)
def test_bad_bounds_are_one_line_naming_the_constraint(metric, bound):
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(_with_constraints({metric: bound}))
    message = str(err.value)
    assert "\n" not in message and len(message) < 300
    assert f"tuning.constraints.{metric}" in message


@QUICK
@given(st.one_of(st.lists(st.integers(), max_size=2), st.text(max_size=5), st.floats()))
def test_constraints_must_be_a_table(value):
    with pytest.raises(ConfigError, match="constraints must be a table"):
        parse_constraints(value)


@QUICK
@given(
    st.sampled_from(CONSTRAINT_METRICS),
    st.floats(1e-3, 1e3),
    st.one_of(st.floats(0.0, 1e4), st.just(math.nan), st.just(math.inf)),
    st.floats(0.1, 100.0),
)
def test_the_host_violation_is_the_device_violation(metric, bound, value, t1):
    """The report's formula and the swarm's (smcjax._tuning.constraints.violations) agree."""
    import jax.numpy as jnp

    from smcjax._tuning.constraints import violations

    device_value = jnp.nan if math.isinf(value) else value
    values, amounts = violations({metric: device_value}, (metric,), jnp.asarray([bound]), t1)
    expected = violation(metric, value, bound, t1)
    assert float(amounts[0]) == pytest.approx(expected, rel=1e-15, abs=0.0)
    report = constraint_report({metric: float(values[0])}, {metric: bound}, t1)
    assert report["feasible"] == (expected == 0.0) == (value <= bound)
    entry = report["constraints"][metric]
    if math.isnan(value) or math.isinf(value):
        assert entry["value"] is None and entry["margin"] is None
    else:
        assert entry["margin"] == bound - value


def test_an_event_that_never_occurs_is_worse_than_any_time_the_horizon_shows():
    for bound in (0.5, 2.0, 50.0):
        never = violation("settling_time", math.nan, bound, 10.0)
        assert never > violation("settling_time", 10.0, bound, 10.0) and never >= 1.0
    assert violation("max_abs_u", math.nan, 1.0, 10.0) == math.inf


def test_the_gains_document_records_feasibility_and_readers_check_it():
    scenario = scenario_from_dict(_with_constraints({"max_abs_u": 0.1}))
    report = constraint_report({"max_abs_u": 9.0}, {"max_abs_u": 0.1}, 10.0)
    document = gains_document(
        scenario, scenario.controller.gains, feasible=False, constraints=report
    )
    assert check_gains_envelope(document, "g.json") is document
    note = infeasible_note(document)
    assert note is not None and "max_abs_u" in note and "\n" not in note
    assert infeasible_note({**document, "feasible": True}) is None
    for bad in ("no", 0, None, [True]):
        with pytest.raises(ConfigError, match="'feasible' must be true or false"):
            check_gains_envelope({**document, "feasible": bad}, "g.json")
    for bad in ("x", [], {"feasible": False}):
        with pytest.raises(ConfigError, match="'constraints' must be"):
            check_gains_envelope({**document, "constraints": bad}, "g.json")


def test_a_bad_constraint_is_exit_2_on_the_command_line(cli, tmp_path):
    text = (ROOT / "examples" / "van_der_pol_tracking.toml").read_text()
    for table, expected in (
        ("{ settling_tme = 2.0 }", "unknown constraint metric 'settling_tme'; valid: "),
        ("{ max_abs_u = -1.0 }", "tuning.constraints.max_abs_u must be > 0"),
        ("{ overshoot = inf }", "tuning.constraints.overshoot must be finite"),
    ):
        path = tmp_path / "bad.toml"
        path.write_text(text.replace("objective = ", f"constraints = {table}\nobjective = "))
        run = cli("tune", path, "--out", tmp_path / "g.json", "--quiet")
        assert run.returncode == 2 and run.stdout == ""
        assert run.stderr.count("\n") == 1 and expected in run.stderr
        assert not (tmp_path / "g.json").exists()
