"""``smcjax tune --robust`` and ``smcjax refine --robust`` end to end, and the refusals.

The closed loop is the 1-SMC on Van der Pol with a +-10 % input gain b, on a 0.3 s horizon:
the cheapest model-based law to compile, under two sine disturbances (one stacked block). Its
sign switching makes the robust refinement follow the robust cost of the tanh surrogate.
"""

import json

import pytest

SCENARIO_TOML = """
[plant]
name = "van_der_pol"

[controller]
name = "smc"
gains = { lam = 5.0, k = 5.0, eps = 1.0 }
switching = "sign"
u_limit = 200.0

[reference]
kind = "sine"
amplitude = 0.1

[disturbance]
kind = "sine"
amplitude = 10.0

[simulation]
t1 = 0.3
dt = 0.01
x0 = [0.05, 0.0]

[tuning]
bounds = { lam = [0.5, 50.0], k = [0.5, 50.0] }
"""
ROBUST = """
[robust]
vary = { b = 0.1 }
disturbances = [
    { kind = "sine", amplitude = 10.0 },
    { kind = "sine", amplitude = 5.0, omega = 2.0 },
]
aggregate = "worst"
"""
SWARM = ["--particles", "6", "--subswarms", "2", "--iterations", "3", "--seed", "0"]


def _one_line_error(stderr, fragment):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smcjax: error: "), stderr
    assert fragment in lines[0] and "Traceback" not in stderr


def test_robust_tune_then_refine_report_every_scenario(tmp_path, cli):
    (tmp_path / "vdp.toml").write_text(SCENARIO_TOML + ROBUST)
    tuned = cli("tune", "vdp.toml", "--robust", *SWARM, "--quiet", "--out", "G.json", cwd=tmp_path)
    assert tuned.returncode == 0, tuned.stderr
    gains = json.loads((tmp_path / "G.json").read_text())
    report = gains["robust"]
    assert report["aggregate"] == "worst" and report["shape"] == [2, 2]
    grid = sorted((e["disturbance"]["amplitude"], e["params"]["b"]) for e in report["scenarios"])
    assert grid == [(5.0, 0.9), (5.0, 1.1), (10.0, 0.9), (10.0, 1.1)]
    assert report["value"] == max(e["cost"] for e in report["scenarios"])
    assert report["value"] == pytest.approx(gains["cost"], rel=1e-12)
    assert "robust grid: 2 parameter x 2 disturbance" in tuned.stdout
    assert "b=0.9" in tuned.stdout and "sine(amplitude=10, omega=1)" in tuned.stdout

    out = tmp_path / "R.json"
    refined = cli("refine", tmp_path / "G.json", "--robust", "--steps", "5", "--out", out)
    assert refined.returncode == 0, refined.stderr
    assert "robust grid: 2 parameter x 2 disturbance" in refined.stdout
    document = json.loads(out.read_text())
    step, report = document["refinement"], document["robust"]
    assert step["start_cost"] == pytest.approx(gains["cost"], rel=1e-12)
    assert step["final_cost"] <= step["start_cost"]
    assert step["surrogate"] == {"switching": "tanh", "boundary": 0.05}
    assert report["value"] == pytest.approx(step["final_cost"], rel=1e-12)
    assert len(report["scenarios"]) == 4


def test_robust_errors_exit_2(tmp_path, cli):
    (tmp_path / "bad.toml").write_text(SCENARIO_TOML + ROBUST.replace("worst", "median"))
    done = cli("tune", "bad.toml", "--out", "G.json", cwd=tmp_path)
    assert done.returncode == 2
    _one_line_error(done.stderr, "unknown robust aggregate 'median'; valid: mean, worst, cvar")

    cases = {
        "unknown_key.toml": (ROBUST + "spread = 2\n", "unknown key 'spread' in [robust]"),
        "unknown_param.toml": (
            ROBUST.replace("b = 0.1", "mass = 0.1"),
            "unknown van_der_pol parameter 'mass' in [robust] vary; valid: a, mu, b",
        ),
        "none.toml": ("", "the scenario has no [robust] table"),
    }
    for name, (robust, fragment) in cases.items():
        (tmp_path / name).write_text(SCENARIO_TOML + robust)
        done = cli("tune", tmp_path / name, "--robust", "--out", "G.json", cwd=tmp_path)
        assert done.returncode == 2
        _one_line_error(done.stderr, fragment)
