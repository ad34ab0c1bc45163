"""Fixtures of the bridge tests (helpers live in tank_helpers.py)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

# The helpers are a plain module next to this file, importable under any import mode.
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

from tank_helpers import gains_document  # noqa: E402


@pytest.fixture
def gains_file(tmp_path):
    """Write a GAINS.json (keyword arguments as for :func:`gains_document`), return its path."""

    def write(name: str = "GAINS.json", document: dict | None = None, **kwargs) -> Path:
        path = tmp_path / name
        path.write_text(json.dumps(document if document is not None else gains_document(**kwargs)))
        return path

    return write


@pytest.fixture
def instant_clock(monkeypatch):
    """``tank run`` on a virtual clock: a run of any length takes no wall time, and every
    step runs at its deadline (no missed or late steps on a loaded machine). ``--speed`` is
    still checked as the real clock checks it."""
    import smcjax.bridge as bridge

    real = bridge.ScaledClock

    def make(speed: float = 1.0):
        real(speed)
        return bridge.VirtualClock()

    monkeypatch.setattr(bridge, "ScaledClock", make)
