"""Fixtures of the chattering tests (the scenarios live in chattering_helpers.py): each test
that simulates the issue's case reuses the one compiled rollout."""

import sys
from pathlib import Path

import pytest

import smcjax as sj

# The helpers are a plain module next to this file, importable under any import mode.
if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))

from chattering_helpers import vdp_dict  # noqa: E402


@pytest.fixture(scope="session")
def vdp():
    """Factory ``(controller=None, *, lag=0.01, **simulation) -> Scenario``."""

    def make(controller=None, *, lag=0.01, **simulation):
        return sj.scenario_from_dict(vdp_dict(controller, lag=lag, **simulation))

    return make


@pytest.fixture(scope="session")
def super_twisting_result(vdp):
    """:func:`smcjax.chattering` of the issue's case."""
    return sj.chattering(vdp())
