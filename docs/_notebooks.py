"""The notebooks run once for both the tests and the site.

``tests/test_notebooks.py`` runs each notebook (:func:`execute`) and keeps the executed copy
in ``.cache/notebooks/`` (ignored by git); ``make docs`` (docs/_hooks.py) shows that copy,
and runs a notebook itself only when its copy is missing or stale. A copy is stale when the
notebook, the package or the example scenarios changed since it ran: its metadata records
the :func:`fingerprint` of those files.
"""

import hashlib
import os
import tempfile
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
# The site's files are found below a folder by their path in the repository: the copies are
# .cache/notebooks/notebooks/NAME.ipynb, shown as notebooks/NAME.ipynb.
EXECUTED = ROOT / ".cache" / "notebooks"
# Generous: each notebook takes well under a minute on an idle two-core machine.
TIMEOUT_S = 600
_KEY = "smcjax_fingerprint"


def fingerprint(name: str) -> str:
    """SHA-256 of the notebook and of everything its outputs depend on in the repository."""
    digest = hashlib.sha256()
    sources = sorted((ROOT / "src").rglob("*.py")) + sorted((ROOT / "examples").glob("*"))
    for path in [NOTEBOOKS / f"{name}.ipynb", *sources]:
        if path.is_file():
            digest.update(path.relative_to(ROOT).as_posix().encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def executed_path(name: str) -> Path:
    return EXECUTED / "notebooks" / f"{name}.ipynb"


def fresh_copy(name: str) -> Path | None:
    """The executed copy of ``notebooks/NAME.ipynb`` if it ran on the current sources."""
    path = executed_path(name)
    try:
        recorded = nbformat.read(path, as_version=4).metadata.get(_KEY)
    except (OSError, ValueError):
        return None
    return path if recorded == fingerprint(name) else None


def execute(name: str):
    """Run ``notebooks/NAME.ipynb`` top to bottom in a fresh kernel (from ``notebooks/``) and
    keep the executed copy; returns the executed notebook."""
    key = fingerprint(name)  # of the sources as they are when it starts
    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    client = NotebookClient(
        notebook,
        timeout=TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    client.execute()
    notebook.metadata[_KEY] = key
    path = executed_path(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Written beside and renamed: a docs build never reads a half-written copy.
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{name}-", suffix=".ipynb")
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as file:
            nbformat.write(notebook, file)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return notebook
