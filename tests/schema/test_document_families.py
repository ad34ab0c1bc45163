"""Families of bad documents through the one schema: every outcome is a valid document or one
ConfigError line, whatever the mutation (hypothesis), for scenarios and GAINS files alike.

Also the named defects of the new-user review: values that overflowed, divided by zero or
were accepted though wrong, files that are not UTF-8, nesting and integer limits. A sample
goes through the command line (in-process, conftest's ``cli``): exit 2, one line, no
traceback.
"""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax import ConfigError
from smcjax._spec.schema import (
    gains_document,
    load_scenario,
    read_gains_document,
    scenario_from_dict,
    scenario_from_gains_document,
)
from smcjax.bridge import load_gains, parse_gains

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))
BUILT_IN = [p for p in EXAMPLES if p.stem != "dc_motor_user_plant"]
DOCUMENTS = {p.stem: tomllib.loads(p.read_text()) for p in BUILT_IN}
TANK = load_scenario(ROOT / "examples" / "conical_tank_leak.toml")
TANK_GAINS = gains_document(TANK, TANK.controller.gains)
MAX_LINE = 600

ODD_VALUES = st.one_of(
    st.integers(min_value=-(10**400), max_value=10**400),
    st.sampled_from([10**400, -(10**400), 0, -1, 1e308, -1e308, 1e-300, 5e-324, 0.0, -0.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.just("x" * 1_000_000),
    st.booleans(),
    st.none(),
    st.lists(st.integers(), max_size=3),
    st.builds(lambda: [["Kp"]]),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


def _paths(node, prefix=()):
    """Every (path to a value) in a nested document."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


@st.composite
def mutated(draw, documents):
    """A valid document with one value replaced, a key deleted or an unknown key added."""
    document = copy.deepcopy(draw(st.sampled_from(documents)))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(document) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = document
        for key in path[:-1]:
            parent = parent[key]
        how = draw(st.sampled_from(["replace", "delete", "add"]))
        if how == "replace":
            parent[path[-1]] = copy.deepcopy(draw(ODD_VALUES))
        elif how == "delete" and isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["x" * 100_000, "unknown", "Kp"]))] = draw(ODD_VALUES)
    return document


def _one_line(err: ConfigError) -> str:
    message = str(err)
    assert "\n" not in message, message[:300]
    assert len(message) <= MAX_LINE, f"{len(message)} characters: {message[:200]}"
    return message


QUICK = settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))


@QUICK
@given(mutated(list(DOCUMENTS.values())))
def test_mutated_scenarios_are_valid_or_one_line(document):
    try:
        scenario = scenario_from_dict(document)
    except ConfigError as err:
        _one_line(err)
    else:
        resolved = scenario.to_dict()
        assert scenario_from_dict(resolved).to_dict() == resolved  # valid means round-trips


@QUICK
@given(mutated([TANK_GAINS]))
def test_mutated_gains_files_are_valid_or_one_line_for_core_and_bridge(document):
    """The core (``refine``'s reader) and the bridge (``tank run``'s, which fills documented
    defaults for the sections a hand-written file leaves out) read through one schema."""
    for read in (
        lambda d: scenario_from_gains_document(d, "G.json"),
        lambda d: parse_gains(d, source="G.json"),
    ):
        try:
            read(document)
        except ConfigError as err:
            _one_line(err)


def _with(document: dict, path: str, value) -> dict:
    document = copy.deepcopy(document)
    *parents, last = path.split(".")
    node = document
    for key in parents:
        node = node.setdefault(key, {})
    node[last] = value
    return document


PENDULUM = DOCUMENTS["pendulum_stabilisation"]
VDP = DOCUMENTS["van_der_pol_tracking"]
TANK_DOC = DOCUMENTS["conical_tank_leak"]
REFUSED = {
    "omega 1e200": (_with(VDP, "reference.omega", 1e200), "omega"),
    "amplitude 1e308": (_with(VDP, "reference.amplitude", 1e308), "amplitude"),
    "pendulum l 1e200 via scale": (_with(PENDULUM, "plant.scale", {"l": 1e200}), "l ="),
    "tank discharge 0": (_with(TANK_DOC, "plant.params.discharge", 0.0), "discharge"),
    "tank H 1e300": (_with(TANK_DOC, "plant.params.H", 1e300), "H"),
    "tank R 1e-300": (_with(TANK_DOC, "plant.params.R", 1e-300), "R"),
    "tank R 0": (_with(TANK_DOC, "plant.params.R", 0.0), "R"),
    "negative leak": (_with(TANK_DOC, "plant.params.leak", -1.0), "leak"),
    "hf_tau 0": (_with(VDP, "simulation.hf_tau", 0.0), "hf_tau"),
    "hf_tau negative": (_with(VDP, "simulation.hf_tau", -0.1), "hf_tau"),
    "negative weight": (_with(VDP, "tuning.weights", {"chattering": -1.0}), "chattering"),
    "band 0": (_with(VDP, "simulation.band", 0.0), "band"),
    "band negative": (_with(VDP, "simulation.band", -0.02), "band"),
    "negative mass": (_with(PENDULUM, "plant.params.m", -0.1), "m must be positive"),
    "negative inertia": (_with(PENDULUM, "plant.params.I", -0.006), "I must be non-negative"),
    "dt 1e-300": (_with(VDP, "simulation.dt", 1e-300), "steps"),
    "unhashable log_scale": (_with(VDP, "tuning.log_scale", [["Kp"]]), "log_scale"),
    "integer beyond float": (_with(VDP, "simulation.t1", 10**400), "t1"),
    "1 MB plant name": (_with(VDP, "plant.name", "p" * 1_000_000), "unknown plant"),
    "1 MB table name": ({**VDP, "x" * 1_000_000: {}}, "unknown table"),
    "Van der Pol b 0": (_with(VDP, "plant.params.b", 0.0), "b must be nonzero"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_values_that_overflowed_or_were_wrong_are_refused(case):
    document, fragment = REFUSED[case]
    with pytest.raises(ConfigError) as caught:
        scenario_from_dict(document)
    assert fragment in _one_line(caught.value)


BAD_BYTES = {
    "latin-1 comment": "# r\xe9glage du r\xe9servoir\n".encode("latin-1"),
    "utf-16": '[plant]\nname = "van_der_pol"\n'.encode("utf-16"),
    "binary": bytes(range(256)),
    "deep TOML": b"a = " + b"[" * 1000 + b"]" * 1000,
    "deep JSON": b"[" * 1000 + b"]" * 1000,
    "long integer": b"a = 1" + b"0" * 5000,
    "long JSON integer": b'{"schema": "smcjax.gains/1", "gains": {"Kp": 1' + b"0" * 5000 + b"}}",
}


@pytest.mark.parametrize("case", sorted(BAD_BYTES))
def test_unreadable_files_are_one_line_for_scenarios_and_gains_files(case, tmp_path):
    path = tmp_path / "file"
    path.write_bytes(BAD_BYTES[case])
    for read in (load_scenario, read_gains_document, load_gains):
        with pytest.raises(ConfigError) as caught:
            read(path)
        _one_line(caught.value)


def test_a_gains_file_missing_a_gain_is_refused_by_every_reader():
    document = copy.deepcopy(TANK_GAINS)
    del document["gains"]["ksc"]
    for read in (
        lambda d: scenario_from_gains_document(d, "G.json"),
        lambda d: parse_gains(d, source="G.json"),
    ):
        with pytest.raises(ConfigError, match="missing gains ksc"):
            read(document)


def test_a_sample_through_the_cli_exits_2_with_one_line(tmp_path, cli):
    """Latin-1, deep nesting, tank discharge = 0 and a 1 MB name, as scenario files; a
    UTF-16 GAINS.json."""
    cases = {
        "latin.toml": BAD_BYTES["latin-1 comment"]
        + (ROOT / "examples/van_der_pol_tracking.toml").read_bytes(),
        "deep.toml": BAD_BYTES["deep TOML"],
        "zero.toml": (ROOT / "examples/conical_tank_leak.toml")
        .read_bytes()
        .replace(b"[plant]", b"[plant]\nparams.discharge = 0.0", 1),
        "long.toml": b'[plant]\nname = "' + b"p" * 1_000_000 + b'"\n',
    }
    (tmp_path / "G.json").write_bytes(json.dumps(TANK_GAINS).encode("utf-16"))
    runs = []
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        runs.append(["simulate", name, "--out", "o.csv"])
    runs.append(
        [
            "simulate",
            str(ROOT / "examples/conical_tank_leak.toml"),
            "--gains",
            "G.json",
            "--out",
            "o.csv",
        ]
    )
    for args in runs:
        done = cli(*args, cwd=tmp_path)
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2, (args, done.stderr[-500:])
        assert len(lines) == 1 and lines[0].startswith("smcjax: error: "), done.stderr[:500]
        assert len(lines[0]) <= MAX_LINE and "Traceback" not in done.stderr
    assert not (tmp_path / "o.csv").exists()
