"""smcjax as a user gets it: a wheel, installed outside the checkout.

The wheel ships the example scenarios that ``smcjax demo`` and ``smcjax reproduce`` run
(src/smcjax/examples links to examples/; the build copies the files in). The quick
reproduction runs from the same installed wheel in tests/reproduce/test_reproduce_cli.py.
"""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_ships_every_example_scenario(installed_smcjax):
    names = zipfile.ZipFile(installed_smcjax.wheel).namelist()
    shipped = sorted(Path(n).name for n in names if n.startswith("smcjax/examples/"))
    # The scenarios, and the user-plant modules that some of them name (module:attribute).
    expected = [p.name for p in (ROOT / "examples").iterdir() if p.suffix in (".toml", ".py")]
    assert shipped == sorted(expected)
    assert not any(n.endswith(".pyc") for n in names)


def test_the_installed_package_is_the_one_imported(installed_smcjax):
    completed = subprocess.run(
        [sys.executable, "-c", "import smcjax; print(smcjax.__file__)"],
        capture_output=True,
        text=True,
        cwd=installed_smcjax.cwd,
        env=installed_smcjax.env,
        check=True,
    )
    imported = Path(completed.stdout.strip()).resolve()
    assert imported.is_relative_to(installed_smcjax.target.resolve())


@pytest.mark.slow
def test_demo_runs_from_the_installed_wheel(installed_smcjax):
    out = installed_smcjax.cwd / "demo"
    completed = subprocess.run(
        [installed_smcjax.command, "demo", "--particles", "5", "--iterations", "2"]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        cwd=installed_smcjax.cwd,
        env=installed_smcjax.env,
        timeout=600,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert "scenario: van_der_pol_tracking.toml" in completed.stdout
    for name in ("gains.json", "metrics.md", "metrics.json", "response.png", "convergence.png"):
        assert (out / name).stat().st_size > 0
