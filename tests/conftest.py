"""Test-session settings and shared fixtures.

smcjax's persistent compilation cache (``SMCJAX_CACHE_DIR``) is ``.cache/test-xla/`` in the
checkout (ignored by git), never the user's own: the same closed-loop programs are compiled
by many tests, by the CLI subprocesses and notebook kernels (which inherit the environment)
and by every later session, which loads them instead. It must be set before smcjax is
imported; a cache folder given to JAX itself would take precedence, so it is removed from
the environment. The pytest-xdist workers and those subprocesses write the folder at the same
time: a size limit (``JAX_COMPILATION_CACHE_MAX_SIZE``) turns on JAX's file lock around each
entry's read and write (``filelock``), so no process reads an entry another is still writing.

``pytest_collection_modifyitems``: for pytest-xdist's ``--dist loadgroup`` (``make test``),
the tests of one file run in one worker, so a module or session fixture (a wheel build, a
quick reproduction, a docs build) runs once; the notebooks, each in a kernel of its own, are
spread over the workers. The ``slow`` tests start first, so that no long one is left for the
end while the other worker idles.

``cli``: the ``smcjax`` command in this process. ``installed_smcjax``: the wheel built from
this checkout, installed outside it.
"""

import dataclasses
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import filelock  # noqa: F401  (JAX's cache lock: a missing package fails here, not later)
import pytest

# The shared helper modules of the test packages (float_strategies.py), importable under any
# import mode.
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[1]
XLA_CACHE = ROOT / ".cache" / "test-xla"
# Past this size JAX deletes the least recently used entries (the whole suite writes ~30 MB).
XLA_CACHE_BYTES = 2 * 2**30

os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
os.environ["SMCJAX_CACHE_DIR"] = str(XLA_CACHE)
os.environ["JAX_COMPILATION_CACHE_MAX_SIZE"] = str(XLA_CACHE_BYTES)

# Test files whose tests are spread over the xdist workers one by one: each is independent
# of the others and costs a process of its own.
SPREAD = {"tests/test_notebooks.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = Path(item.path).relative_to(ROOT).as_posix()
        if path not in SPREAD:
            item.add_marker(pytest.mark.xdist_group(path))
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable


# --- the command line, in-process ---------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CliRun:
    """What one ``smcjax`` command did (the names of :class:`subprocess.CompletedProcess`)."""

    args: tuple
    returncode: int
    stdout: str
    stderr: str


def _exit_status(code) -> int:
    """The exit status ``sys.exit(code)`` gives a process (a message is printed, status 1)."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


# What Python's default warning filters ignore (outside ``__main__``).
_IGNORED_BY_DEFAULT = (
    DeprecationWarning,
    PendingDeprecationWarning,
    ImportWarning,
    ResourceWarning,
)


def _show_on_stderr(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


@pytest.fixture
def cli(capsys):
    """``cli(*args, cwd=None) -> CliRun``: ``smcjax ARGS`` run by the entry point that
    ``python -m smcjax`` exits with (``smcjax._cli.main.main``), in this process, from
    ``cwd``: the exit status a process would have (a ``SystemExit``'s code, 2 for a
    ``ConfigError``), its stdout and its stderr. Warnings go to stderr under Python's default
    filters, as in a process of its own; an uncaught exception (a traceback) fails the test.

    One real process per subcommand is enough to test the console entry point; the rest
    saves a JAX import (about 2 s) each."""
    from smcjax._cli.main import main

    def run(*args, cwd=None) -> CliRun:
        argv = [str(arg) for arg in args]
        capsys.readouterr()  # what the test printed before is not the command's
        before = Path.cwd()
        with warnings.catch_warnings():
            warnings.resetwarnings()  # Python's defaults, not pytest's
            for category in _IGNORED_BY_DEFAULT:
                warnings.simplefilter("ignore", category)
            warnings.showwarning = _show_on_stderr
            try:
                if cwd is not None:
                    os.chdir(cwd)
                try:
                    returncode = main(argv)
                except SystemExit as stop:  # argparse's usage errors and --help
                    returncode = _exit_status(stop.code)
            finally:
                os.chdir(before)
        out, err = capsys.readouterr()
        return CliRun(tuple(argv), returncode, out, err)

    return run


# --- smcjax as a user installs it ----------------------------------------------------------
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
