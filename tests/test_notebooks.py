"""The notebooks run top to bottom (nbclient, a fresh kernel each), and are stored clean:
no outputs, no execution counts, no machine paths.

Each notebook runs once for the tests and the site: docs/_notebooks.py runs it and keeps the
executed copy, which ``make docs`` shows (it runs a notebook only when its copy is missing
or stale).
"""

import importlib.util
import json
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
_spec = importlib.util.spec_from_file_location("_notebooks", ROOT / "docs" / "_notebooks.py")
runner = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(runner)
NAMES = (
    "01_quickstart",
    "02_mpso_tuning",
    "03_refine_robust",
    "04_tank_bridge",
    "05_bring_your_own_plant",
    "06_identify",
    "07_output_feedback",
)


def test_every_notebook_is_listed():
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == list(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_without_outputs(name):
    path = NOTEBOOKS / f"{name}.ipynb"
    notebook = nbformat.read(path, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None
    text = path.read_text()
    # No absolute paths: neither this checkout's location nor a home or temporary folder.
    for absolute in (str(NOTEBOOKS.parent.resolve()), "/home/", "/tmp/"):
        assert absolute not in text
    json.loads(text)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name):
    notebook = runner.execute(name)
    errors = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.output_type == "error"
    ]
    assert not errors
    assert runner.fresh_copy(name) == runner.executed_path(name)
