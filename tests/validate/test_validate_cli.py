"""``smcjax validate`` and ``smcjax sensitivity``: their reports are the library's, a plot,
``--scenario``, and bad input as one line with exit status 2."""

import json
import math
import subprocess
import sys

import tomli_w

import smcjax as sj
from smcjax._spec.schema import gains_document, scenario_from_dict


def _gains_file(tmp_path, data, name="g.json"):
    scenario = scenario_from_dict(data)
    path = tmp_path / name
    path.write_text(json.dumps(gains_document(scenario, dict(scenario.controller.gains))))
    return path, scenario


def _same(printed, summary):
    """JSON's null for the summary's infinities (the commands' strict JSON)."""
    if isinstance(summary, dict):
        assert set(printed) == set(summary)
        for key in summary:
            _same(printed[key], summary[key])
    elif isinstance(summary, float) and not math.isfinite(summary):
        assert printed is None
    else:
        assert printed == summary


def test_validate_prints_the_library_summary_and_plots(tmp_path, cli, vdp):
    vdp["tuning"]["constraints"] = {"max_abs_u": 1e6}
    path, scenario = _gains_file(tmp_path, vdp)
    run = cli("validate", path, "--samples", "12", "--seed", "4", "--batch", "12", "--json")
    assert run.returncode == 0, run.stderr
    summary = sj.validate(scenario, samples=12, seed=4, batch=12).summary()
    _same(json.loads(run.stdout), summary)
    plot = tmp_path / "hist.png"
    run = cli("validate", path, "--samples", "12", "--seed", "4", "--batch", "12", "--plot", plot)
    assert run.returncode == 0 and "validated on 12 held-out samples (seed 4)" in run.stdout
    assert "constraints met by 100.0 % of the samples" in run.stdout
    assert plot.stat().st_size > 0


def test_validate_on_another_scenario(tmp_path, cli, vdp):
    robust = vdp.pop("robust")
    path, _ = _gains_file(tmp_path, vdp)
    run = cli("validate", path, "--samples", "3", "--quiet", "--json")
    assert run.returncode == 0 and run.stderr.count("\n") == 1
    # Without a distribution or box: every parameter of the plant within +-10 %.
    assert "drawing a, mu, b uniform within +-10 %" in run.stderr
    drawn = json.loads(run.stdout)["distribution"]
    assert drawn == {name: {"kind": "uniform", "rel": 0.1} for name in ("a", "mu", "b")}
    toml = tmp_path / "with_distribution.toml"
    toml.write_text(tomli_w.dumps({**vdp, "robust": robust}))
    run = cli("validate", path, "--scenario", toml, "--samples", "12", "--batch", "12", "--json")
    assert run.returncode == 0, run.stderr
    expected = sj.validate(scenario_from_dict({**vdp, "robust": robust}), samples=12, batch=12)
    _same(json.loads(run.stdout), expected.summary())


def test_bad_options_are_one_line_exit_2(tmp_path, cli, vdp):
    path, _ = _gains_file(tmp_path, vdp)
    for args, expected in (
        (("validate", path, "--samples", "0"), "--samples"),
        (("validate", path, "--seed", "-1"), "--seed"),
        (("validate", path, "--plot", tmp_path / "h.xyz"), "--plot"),
        (("validate", tmp_path / "missing.json"), "no such gains file"),  # the path shortened
        (("sensitivity", path, "--samples", "1"), "--samples"),
        (("sensitivity", path, "--metrics", "ise,wobble"), "unknown metric 'wobble'"),
    ):
        run = cli(*args)
        assert run.returncode == 2 and run.stdout == "", args
        assert run.stderr.count("\n") == 1 and expected in run.stderr, run.stderr


def test_sensitivity_prints_the_library_result(tmp_path, cli, vdp):
    path, scenario = _gains_file(tmp_path, vdp)
    args = ("--samples", "16", "--resamples", "20", "--metrics", "cost,ise")
    run = cli("sensitivity", path, *args, "--json")
    assert run.returncode == 0, run.stderr
    expected = sj.sensitivity(scenario, samples=16, resamples=20, metrics=("cost", "ise"))
    _same(json.loads(run.stdout), json.loads(json.dumps(expected.summary())))
    run = cli("sensitivity", path, *args)
    assert run.returncode == 0 and "Sobol indices of the cost (16 rows, 64 rollouts" in run.stdout
    assert "d cost / d parameter" in run.stdout and "d metric / d gain" in run.stdout


def test_validate_in_a_process(tmp_path, vdp):
    path, scenario = _gains_file(tmp_path, vdp)
    done = subprocess.run(
        [sys.executable, "-m", "smcjax", "validate", str(path), "--samples", "5", "--json"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    _same(json.loads(done.stdout), sj.validate(scenario, samples=5).summary())
