"""Test-session settings.

smcjax's persistent compilation cache (``SMCJAX_CACHE_DIR``) in a temporary folder, never the
user's own, shared with the CLI subprocesses through the environment: the same closed-loop
programs are compiled by many tests and commands, and compiling them once keeps the suite
within its time budget. It must be set before smcjax is imported; a cache folder given to JAX
itself would take precedence, so it is removed from the environment.

``installed_smcjax``: the wheel built from this checkout, installed outside it.
"""

import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
os.environ["SMCJAX_CACHE_DIR"] = tempfile.mkdtemp(prefix="smcjax-xla-")


# --- smcjax as a user installs it ----------------------------------------------------------
ROOT = Path(__file__).resolve().parents[1]
# What the wheel is built from: the package, its metadata and what it links to (examples/).
WHEEL_SOURCES = ("pyproject.toml", "README.md", "LICENSE", "src", "examples")


@dataclasses.dataclass(frozen=True)
class InstalledSmcjax:
    """The wheel built from this checkout, installed into ``target`` (outside the checkout)."""

    wheel: Path
    target: Path
    command: Path  # the ``smcjax`` console script of the installed wheel
    env: dict  # PYTHONPATH is the target alone: no source tree of the checkout
    cwd: Path  # an empty folder outside the checkout to run from


@pytest.fixture(scope="session")
def installed_smcjax(tmp_path_factory) -> InstalledSmcjax:
    """Build the wheel (offline: no build isolation, no index) from a copy of the sources,
    then ``pip install --no-deps --target`` it: the test environment has the dependencies,
    and a network install of JAX would be slow."""
    base = tmp_path_factory.mktemp("wheel")
    tree = base / "tree"
    tree.mkdir()
    for name in WHEEL_SOURCES:
        source = ROOT / name
        if source.is_dir():
            ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
            shutil.copytree(source, tree / name, symlinks=True, ignore=ignore)
        else:
            shutil.copy2(source, tree / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    dist, target = base / "dist", base / "site"
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", dist, "."],
        cwd=tree,
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("smcjax-*.whl")
    subprocess.run(
        [*pip, "install", "--no-deps", "--no-index", "--target", target, wheel],
        check=True,
        capture_output=True,
    )
    cwd = base / "run"
    cwd.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target)}
    return InstalledSmcjax(wheel, target, target / "bin" / "smcjax", env, cwd)
