"""The rollout's scan (``smcjax._sim.simulate``): how it carries the closed-loop state."""

import dataclasses
from pathlib import Path

import jax
import numpy as np
import pytest

import smcjax as sj
from smcjax._sim import simulate
from smcjax._sim.simulate import rollout

ROOT = Path(__file__).resolve().parents[2]
# Rounding differences over a 0.2 s rollout of well-conditioned loops (1e-15 relative seen).
ROUNDING = 1e-12


@pytest.mark.parametrize(
    "example", ["terminal_van_der_pol", "pendulum_stabilisation", "adaptive_smc_van_der_pol"]
)
def test_the_carry_layout_changes_no_value(example, monkeypatch):
    """The closed-loop state carried whole or as the tuple of its components (the law's
    ``keep_control``) gives the same trace and metrics to rounding, in both modes and with a
    law of its own state: the layout changes how XLA fuses the step's arithmetic (and so
    where it contracts a multiply and an add into one rounding), not the arithmetic."""
    scenario = sj.load_scenario(ROOT / "examples" / f"{example}.toml").replace(t1=0.2)
    system, params, x0, config = sj.build_closed_loop(scenario)
    gains = dict(scenario.controller.gains)
    solutions = []
    for apart in (True, False):
        monkeypatch.setattr(simulate, "_apart", lambda system, config, apart=apart: apart)
        # A new function each time: jit's cache is keyed by the function, and the layout is
        # chosen while tracing.
        solutions.append(jax.jit(lambda g: rollout(system, g, params, x0, config))(gains))
    carried_apart, carried_whole = solutions
    for a, b in zip(jax.tree.leaves(carried_apart), jax.tree.leaves(carried_whole), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        scale = np.max(np.abs(b[np.isfinite(b)]), initial=1.0)
        np.testing.assert_allclose(a, b, rtol=ROUNDING, atol=ROUNDING * scale)


def test_the_laws_of_costly_terms_are_carried_apart():
    """The hint reaches the scan: a law that keeps its output is stepped apart, one that does
    not whole, and a diffrax-driven solver always whole."""
    terminal = sj.build_closed_loop(
        sj.load_scenario(ROOT / "examples" / "terminal_van_der_pol.toml")
    )
    pid_smc = sj.build_closed_loop(
        sj.load_scenario(ROOT / "examples" / "van_der_pol_tracking.toml")
    )
    assert simulate._apart(terminal[0], terminal[3])
    assert not simulate._apart(pid_smc[0], pid_smc[3])
    euler = dataclasses.replace(terminal[3], solver="euler")
    assert not simulate._apart(terminal[0], euler)
