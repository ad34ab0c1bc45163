"""Multi-objective tuning (issue 24, Pareto fronts): the front's points are non-dominated and
equal ``simulate`` of their gains; constrained domination; ``tune --pareto`` and PARETO.json
on the command line (one real process), and its bad options (exit 2)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._spec.schema import check_pareto_document, read_gains_document, scenario_from_dict
from smcjax._tuning.pareto import dominated_mask, tune_pareto

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
OBJECTIVES = ("ise", "chattering")
# A small swarm on a short horizon: the tests share its compiled programs.
SWARM = dict(particles=10, iterations=6, checkpoint_every=3)


def with_tuning(scenario, **tuning):
    data = scenario.to_dict()
    data["tuning"].update(tuning)
    return scenario_from_dict(data, source=scenario.source)


@pytest.fixture(scope="module")
def short_vdp():
    return sj.load_scenario(VDP).replace(t1=2.0)


@pytest.fixture(scope="module")
def front(short_vdp):
    return tune_pareto(short_vdp, OBJECTIVES, seed=3, **SWARM)


def simulated(scenario, gains, names) -> dict:
    system, params, x0, config = sj.build_closed_loop(scenario.replace(gains=gains))
    metrics = sj.simulate(system, gains, params, x0, config, save_trace=False).metrics
    return {name: float(metrics[name]) for name in names}


def test_every_point_is_non_dominated_and_equals_simulate(short_vdp, front):
    values = np.asarray([[p["objectives"][k] for k in OBJECTIVES] for p in front.points])
    assert len(front.points) >= 5
    assert not np.any(dominated_mask(values, np.zeros(len(values))))
    assert np.all(np.diff(values[:, 0]) >= 0)  # sorted by the first objective
    for point in front.points:
        assert sorted(point["gains"]) == sorted(short_vdp.controller.gains)
        expected = simulated(short_vdp, point["gains"], OBJECTIVES)
        for name in OBJECTIVES:
            assert point["objectives"][name] == pytest.approx(expected[name], rel=1e-9)
    own = simulated(short_vdp, short_vdp.controller.gains, OBJECTIVES)
    assert front.scenario_point == pytest.approx(own, rel=1e-9)
    assert len(front.history) == SWARM["iterations"] and front.history[-1] >= len(front.points)


def test_the_document_reads_back_and_a_seed_gives_the_same_front(short_vdp, front):
    document = json.loads(json.dumps(front.to_json()))
    scenario, checked = check_pareto_document(document, "P.json")
    assert checked["objectives"] == list(OBJECTIVES) and checked["algorithm"] == "mopso"
    assert scenario.controller.gains == short_vdp.controller.gains
    again = tune_pareto(short_vdp, OBJECTIVES, seed=3, **SWARM)
    assert again.points == front.points


def test_constrained_domination_keeps_the_front_feasible(short_vdp):
    """A bound on max |u| that some gains meet: every point meets it in simulate; one that none
    can meet: the front is the least violating, marked infeasible."""
    bound = 60.0
    scenario = with_tuning(short_vdp, constraints={"max_abs_u": bound})
    result = tune_pareto(scenario, OBJECTIVES, seed=3, **SWARM)
    assert result.feasible and result.points
    for point in result.points:
        assert point["violation"] == 0.0
        assert simulated(scenario, point["gains"], ("max_abs_u",))["max_abs_u"] <= bound
    tight = with_tuning(short_vdp, constraints={"max_abs_u": 1e-6})
    result = tune_pareto(tight, OBJECTIVES, seed=3, **SWARM)
    assert not result.feasible
    violations = {point["violation"] for point in result.points}
    assert len(violations) == 1 and min(violations) > 0  # the least violating only
    assert result.to_json()["feasible"] is False


def test_a_robust_front_aggregates_each_objective_over_the_grid(short_vdp):
    """With ``robust``, each point's objectives are the worst over the [robust] corners of
    ``simulate`` (the true plant varied, the controller's model nominal)."""
    data = short_vdp.to_dict()
    data["robust"] = {"vary": {"mu": 0.2}, "aggregate": "worst"}
    scenario = scenario_from_dict(data, source=short_vdp.source)
    result = tune_pareto(scenario, OBJECTIVES, seed=3, robust=True, **SWARM)
    assert result.points and result.to_json()["robust"] == "worst"
    nominal = scenario.plant.parameters()
    for point in result.points[:4]:
        system, params, x0, config = sj.build_closed_loop(
            scenario.replace(gains=point["gains"]), nominal_model=True
        )
        corners = [
            sj.simulate(system, point["gains"], params._replace(mu=nominal.mu * f), x0, config,
                        save_trace=False).metrics
            for f in (0.8, 1.2)
        ]  # fmt: skip
        for name in OBJECTIVES:
            worst = max(float(m[name]) for m in corners)
            assert point["objectives"][name] == pytest.approx(worst, rel=1e-9)


BAD_NAMES = ["ise", "ise,ise", "ise,nope", "", ",", "ise,iae,itae,effort", "min_abs_g,ise"]
REFUSED = [
    ["--robust"],
    ["--algorithm", "pso"],
    ["--checkpoint", "c.npz"],
    ["--no-random-factors"],
]
BAD_OPTIONS = st.one_of(
    st.sampled_from(BAD_NAMES).map(lambda names: ["--pareto", names]),
    st.sampled_from(REFUSED).map(lambda extra: ["--pareto", "ise,effort", *extra]),
    st.sampled_from([["--archive", "5"], ["--algorithm", "mopso"]]),
)


@settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck))
@given(BAD_OPTIONS)
def test_bad_pareto_options_exit_2_with_one_line(cli, tmp_path, options):
    done = cli("tune", VDP, *options, "--out", tmp_path / "P.json", "--quiet")
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "P.json").exists()


def test_tune_objectives_from_the_scenario_in_a_process(cli, tmp_path, short_vdp):
    """``[tuning] objectives`` makes ``tune`` write PARETO.json and the front's plot (the
    console entry point, one real process); ``pareto pick`` turns a point into gains that
    ``simulate --gains`` reproduces."""
    data = with_tuning(short_vdp, objectives=list(OBJECTIVES)).to_dict()
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(toml_of(data))
    out, plot = tmp_path / "P.json", tmp_path / "front.png"
    done = subprocess.run(
        [sys.executable, "-m", "smcjax", "tune", str(scenario), "--particles", "10",
         "--iterations", "6", "--checkpoint-every", "3", "--seed", "3", "--out", str(out),
         "--plot", str(plot), "--quiet"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "non-dominated points" in done.stdout and plot.stat().st_size > 0
    _, document = check_pareto_document(json.loads(out.read_text()), "P.json")
    gains = tmp_path / "G.json"
    picked = cli("pareto", "pick", out, "--weights", "1,0.2", "--out", gains)
    assert picked.returncode == 0, picked.stderr
    index = read_gains_document(gains)["pareto"]["index"]
    run = cli("simulate", scenario, "--gains", gains, "--out", tmp_path / "t.csv", "--json",
              "--quiet")  # fmt: skip
    metrics = json.loads(run.stdout)
    for name in OBJECTIVES:
        assert metrics[name] == pytest.approx(document["points"][index]["objectives"][name],
                                              rel=1e-9)  # fmt: skip


def toml_of(data: dict) -> str:
    """A scenario dict as TOML (tables of numbers, strings, lists and inline tables)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if v is None:
            raise ValueError("None has no TOML form")
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = []
    for table, entries in data.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {value(v)}" for k, v in entries.items() if v is not None]
    return "\n".join(lines) + "\n"


def test_check_names_the_objectives(cli, tmp_path):
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(VDP.read_text() + 'objectives = ["ise", "chattering"]\n')
    done = cli("check", scenario)
    assert done.returncode == 0, done.stderr
    assert "Pareto front of ise, chattering" in done.stdout
    report = json.loads(cli("check", scenario, "--json").stdout)
    assert report["tuning"]["objectives"] == ["ise", "chattering"]


def test_tune_pareto_json_summary(cli, tmp_path, short_vdp, front):
    """``--json``: one object on stdout, the front's size and the points better than the
    scenario's gains (the swarm of the fixture: the same front, its programs reused)."""
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(toml_of(short_vdp.to_dict()))
    done = cli("tune", scenario, "--pareto", "ise,chattering", "--particles", 10,
               "--iterations", 6, "--checkpoint-every", 3, "--seed", 3,
               "--out", tmp_path / "P.json", "--json", "--quiet")  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["points"] == len(front.points) and summary["algorithm"] == "mopso"
    own = front.scenario_point
    better = [i for i, p in enumerate(front.points)
              if all(p["objectives"][k] < own[k] for k in OBJECTIVES)]  # fmt: skip
    assert summary["better_than_scenario"] == better
    assert json.loads((tmp_path / "P.json").read_text())["points"] == front.points
