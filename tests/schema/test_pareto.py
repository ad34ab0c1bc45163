"""``[tuning] objectives``, PARETO.json and ``smcjax pareto pick``: families of bad input
(one line, exit 2) and the pick's normalised weighted sum."""

import copy
import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax._spec.errors import ConfigError
from smcjax._spec.schema import (
    GAINS_SCHEMA,
    PARETO_OBJECTIVES,
    PARETO_SCHEMA,
    check_pareto_document,
    load_scenario,
    pareto_document,
    parse_objective_list,
    parse_objectives,
    pick_index,
    read_gains_document,
    scenario_from_dict,
)

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
QUICK = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
NAMES = st.sampled_from([*PARETO_OBJECTIVES, "min_abs_g", "lyapunov_fraction", "cost", "", "ISE"])


def one_line(err) -> str:
    text = str(err.value) if hasattr(err, "value") else str(err)
    assert "\n" not in text and text
    return text


@QUICK
@given(st.lists(NAMES, max_size=5))
def test_objectives_are_two_or_three_distinct_metrics(names):
    good = (
        all(n in PARETO_OBJECTIVES for n in names)
        and len(set(names)) == len(names)
        and 2 <= len(names) <= 3
    )
    if good:
        assert parse_objectives(names) == tuple(names)
        assert parse_objective_list(",".join(names)) == tuple(names)
        return
    with pytest.raises(ConfigError) as err:
        parse_objectives(names)
    assert "valid: ise, iae" in one_line(err)
    with pytest.raises(ConfigError):
        parse_objective_list(",".join(names))


@QUICK
@given(
    st.one_of(
        st.text(max_size=8),
        st.integers(),
        st.none(),
        st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
        st.lists(st.one_of(st.integers(), st.floats(), st.booleans()), min_size=1, max_size=3),
    )
)
def test_objectives_of_another_type_are_one_line_in_the_scenario(value):
    data = load_scenario(VDP).to_dict()
    data["tuning"]["objectives"] = value
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(data)
    assert "tuning.objectives" in one_line(err)


def test_objectives_round_trip_and_stay_out_of_documents_without_them():
    scenario = load_scenario(VDP)
    assert "objectives" not in scenario.to_dict()["tuning"]
    data = scenario.to_dict()
    data["tuning"]["objectives"] = ["chattering", "ise"]
    again = scenario_from_dict(data)
    assert again.tuning.objectives == ("chattering", "ise")
    assert again.to_dict()["tuning"]["objectives"] == ["chattering", "ise"]


def front(values) -> dict:
    """A PARETO.json document with points of the given (ise, chattering) values."""
    scenario = load_scenario(VDP)
    gains = scenario.controller.gains
    points = [
        {"gains": {**gains, "Kp": 50.0 + i}, "objectives": {"ise": a, "chattering": b}}
        for i, (a, b) in enumerate(values)
    ]
    return pareto_document(scenario, ("ise", "chattering"), points, tuned=["Kp"])


@pytest.fixture(scope="module")
def document():
    return front([(1e-5, 600.0), (2e-5, 300.0), (5e-5, 100.0), (1e-3, 60.0)])


def corruptions():
    """(what, function of a document) pairs that leave it invalid."""

    def setter(path, value):
        def apply(doc):
            target = doc
            for key in path[:-1]:
                target = target[key]
            target[path[-1]] = value
            return doc

        return apply

    def deleter(path):
        def apply(doc):
            target = doc
            for key in path[:-1]:
                target = target[key]
            del target[path[-1]]
            return doc

        return apply

    bad_values = st.one_of(
        st.just(None), st.text(max_size=5), st.just(math.nan), st.just(math.inf),
        st.just(True), st.lists(st.integers(), max_size=2),
    )  # fmt: skip
    return st.one_of(
        st.sampled_from(["schema", "objectives", "scenario", "points"])
        .map(lambda key: deleter((key,))),
        st.tuples(st.just(("schema",)), st.one_of(st.just(GAINS_SCHEMA), st.text(max_size=9)))
        .map(lambda a: setter(*a)),
        st.tuples(st.just(("objectives",)), st.one_of(
            st.just(["ise"]), st.just(["ise", "ise"]), st.just(["ise", "nope"]), bad_values))
        .map(lambda a: setter(*a)),
        st.tuples(st.just(("points",)), st.one_of(st.just([]), bad_values))
        .map(lambda a: setter(*a)),
        st.tuples(st.integers(0, 3), st.sampled_from(["gains", "objectives"]))
        .map(lambda a: deleter(("points", a[0], a[1]))),
        st.tuples(st.integers(0, 3), st.sampled_from(["Kp", "ksc", "k"]), bad_values)
        .map(lambda a: setter(("points", a[0], "gains", a[1]), a[2])),
        st.tuples(st.integers(0, 3), st.just(-1.0))
        .map(lambda a: setter(("points", a[0], "gains", "Kp"), a[1])),
        st.tuples(st.integers(0, 3), st.sampled_from(["ise", "chattering"]), bad_values)
        .map(lambda a: setter(("points", a[0], "objectives", a[1]), a[2])),
        st.integers(0, 3).map(lambda i: setter(("points", i, "objectives", "effort"), 1.0)),
        st.integers(0, 3).map(lambda i: deleter(("points", i, "objectives", "ise"))),
        st.sampled_from(["controller"]).map(lambda k: setter((k,), "smc")),
        st.sampled_from(["plant", "controller"]).map(lambda k: deleter(("scenario", k))),
    )  # fmt: skip


@QUICK
@given(corruptions())
def test_a_damaged_front_is_one_line(document, corrupt):
    with pytest.raises(ConfigError) as err:
        check_pareto_document(corrupt(copy.deepcopy(document)), "P.json")
    one_line(err)


@QUICK
@given(st.one_of(st.integers(), st.lists(st.integers(), max_size=2), st.text(max_size=5)))
def test_a_front_that_is_no_object_is_one_line(value):
    with pytest.raises(ConfigError) as err:
        check_pareto_document(value, "P.json")
    assert PARETO_SCHEMA in one_line(err)


@QUICK
@given(st.integers(-5, 10))
def test_an_index_is_picked_when_in_range(document, index):
    if 0 <= index < 4:
        assert pick_index(document, index=index) == index
    else:
        with pytest.raises(ConfigError) as err:
            pick_index(document, index=index)
        assert "valid: 0 .. 3" in one_line(err)


WEIGHT = st.one_of(st.floats(0, 10), st.just(-1.0), st.just(math.nan), st.just(math.inf))


@QUICK
@given(st.lists(WEIGHT, max_size=4))
def test_bad_weights_are_one_line(document, weights):
    good = len(weights) == 2 and all(math.isfinite(w) and w >= 0 for w in weights)
    good = good and any(w > 0 for w in weights)
    if good:
        assert 0 <= pick_index(document, weights=weights) < 4
    else:
        with pytest.raises(ConfigError) as err:
            pick_index(document, weights=weights)
        assert "--weights" in one_line(err)


POINTS = st.lists(st.tuples(st.floats(1e-6, 1e3), st.floats(1e-6, 1e3)), min_size=1, max_size=8)


@QUICK
@given(POINTS, st.floats(0.0, 5.0), st.floats(0.0, 5.0), st.floats(1e-3, 1e3))
def test_the_weighted_pick_minimises_the_normalised_sum_whatever_the_units(values, w1, w2, scale):
    """The pick is the argmin of sum w_k (f_k - min) / (max - min), and rescaling one
    objective (another unit) does not change it."""
    if w1 == 0 and w2 == 0:
        return
    doc = front(values)
    picked = pick_index(doc, weights=[w1, w2])
    columns = list(zip(*values, strict=True))

    def normalised(k, x):
        low, high = min(columns[k]), max(columns[k])
        return 0.0 if high == low else (x - low) / (high - low)

    scores = [w1 * normalised(0, a) + w2 * normalised(1, b) for a, b in values]
    assert scores[picked] == min(scores) and picked == scores.index(min(scores))
    rescaled = front([(a * scale, b) for a, b in values])
    again = pick_index(rescaled, weights=[w1, w2])
    assert math.isclose(scores[again], scores[picked], rel_tol=1e-9, abs_tol=1e-12)


def test_weights_1_0_pick_the_best_first_objective(document):
    assert pick_index(document, weights=[1, 0]) == 0
    assert pick_index(document, weights=[0, 1]) == 3


# --- the command line ---------------------------------------------------------------------


@pytest.fixture
def front_file(tmp_path, document):
    path = tmp_path / "P.json"
    path.write_text(json.dumps(document))
    return path


def test_pick_writes_a_gains_document_every_command_reads(cli, tmp_path, front_file, document):
    out = tmp_path / "G.json"
    done = cli("pareto", "pick", front_file, "--weights", "1,0.2", "--out", out)
    assert done.returncode == 0, done.stderr
    gains = read_gains_document(out)
    index = pick_index(document, weights=[1.0, 0.2])
    assert gains["gains"] == document["points"][index]["gains"]
    assert gains["pareto"]["index"] == index and gains["pareto"]["weights"] == [1.0, 0.2]
    assert gains["scenario"]["controller"]["gains"] == gains["gains"]
    done = cli("pareto", "pick", front_file, "--index", 3, "--out", out, "--json")
    assert json.loads(done.stdout)["index"] == 3
    assert read_gains_document(out)["gains"] == document["points"][3]["gains"]


@QUICK
@given(
    st.one_of(
        st.tuples(st.just("--index"), st.integers(4, 10**6).map(str)),
        st.tuples(st.just("--index"), st.sampled_from(["-1", "x", "1.5", ""])),
        st.tuples(
            st.just("--weights"),
            st.lists(st.sampled_from(["1", "0", "-1", "x", "nan", "inf", ""]), max_size=4).map(
                ",".join
            ),
        ).filter(lambda a: a[1] not in ("1,0", "0,1", "1,1")),
    )
)
def test_bad_picks_exit_2_with_one_line(cli, tmp_path, front_file, option):
    done = cli("pareto", "pick", front_file, *option, "--out", tmp_path / "G.json")
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and not done.stdout
    assert not (tmp_path / "G.json").exists()


@QUICK
@given(st.binary(max_size=64))
def test_a_corrupted_or_missing_front_exits_2_with_one_line(cli, tmp_path, data):
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    for source in (path, tmp_path / "missing.json", tmp_path):
        done = cli("pareto", "pick", source, "--index", 0, "--out", tmp_path / "G.json")
        assert done.returncode == 2
        assert len(done.stderr.strip().splitlines()) == 1
