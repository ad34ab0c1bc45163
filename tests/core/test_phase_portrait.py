"""smcjax.plot.phase_portrait: the closed loop's trajectories from a grid of initial states
(one vmapped rollout, smcjax._sim.portrait) and its sliding surface."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax import plot

FAMILIES = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
GAINS = {"Kp": 10.0, "Ki": 2.0, "Kd": 1.0, "k": 5.0, "ksc": 1.0}


def vdp_scenario():
    return sj.scenario_from_dict(
        {
            "plant": {"name": "van_der_pol"},
            "controller": {"name": "pid_smc", "gains": GAINS, "boundary": 0.5},
            "reference": {"kind": "sine", "amplitude": 0.5, "omega": 2.0},
            "simulation": {"t1": 0.5, "dt": 0.01, "x0": [0.3, -0.2]},
        }
    )


def test_the_trajectories_are_the_rollouts_and_the_surface_is_s_zero(tmp_path):
    scenario = vdp_scenario()
    tuned = {**GAINS, "Kp": 20.0}
    fig = plot.phase_portrait(
        scenario, tmp_path / "p.png", gains=tuned, span=((-1.0, 1.0), (-2.0, 2.0)), points=3
    )
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x1", "x2 [1/s]")
    lines = [line for line in ax.lines if line.get_gid() == "trajectory"]
    assert len(lines) == 9
    # they start at the 3 x 3 grid of the span, and each is the rollout from its grid point
    # under the given gains
    starts = {tuple(line.get_xydata()[0]) for line in lines}
    assert starts == {(a, b) for a in (-1.0, 0.0, 1.0) for b in (-2.0, 0.0, 2.0)}
    system, params, _, config = sj.build_closed_loop(scenario)
    for index in (0, 5):
        x0 = lines[index].get_xydata()[0]
        solution = sj.simulate(system, tuned, params, x0, config)
        np.testing.assert_allclose(
            lines[index].get_xydata(), np.asarray(solution.states), rtol=1e-12, atol=1e-12
        )
    # the dashed line is s = Kp e + Kd e' = 0 at t = 0 (I = 0): y_d = 0, y_d' = 0.5 * 2
    (contour,) = [c for c in ax.collections if hasattr(c, "levels") and list(c.levels) == [0]]
    vertices = np.concatenate([path.vertices for path in contour.get_paths()])
    assert len(vertices) > 10
    s = tuned["Kp"] * (0.0 - vertices[:, 0]) + tuned["Kd"] * (1.0 - vertices[:, 1])
    np.testing.assert_allclose(s, 0.0, atol=1e-9)
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == ["|s| <= phi = 0.5", "s = 0 (t = 0, I = 0)", "initial states"]


def test_default_axes_and_span_follow_the_output_and_x0():
    scenario = sj.load_scenario(EXAMPLES / "cart_pole_swing_up.toml")
    assert scenario.plant.info.states == ("x", "v", "theta", "omega")
    assert plot._portrait_axes(None, scenario.plant.info.states, "p") == (2, 3)
    assert plot._portrait_span(None, (0.0, 0.0, 0.2, 0.0), (2, 3), "p") == (
        (-0.4, 0.4),
        (-1.0, 1.0),
    )


@FAMILIES
@given(
    states=st.one_of(
        st.lists(st.sampled_from(["x1", "x2", "h", "theta", ""]), max_size=3),
        st.text(max_size=3),
        st.integers(),
    ),
)
def test_bad_states_are_one_line(states):
    if isinstance(states, list) and sorted(states) == ["x1", "x2"]:
        return
    with pytest.raises(sj.ConfigError, match="states must be two different names") as error:
        plot.phase_portrait(vdp_scenario(), states=states)
    assert "\n" not in str(error.value)


@FAMILIES
@given(
    span=st.one_of(
        st.lists(st.tuples(st.floats(allow_nan=True), st.floats(allow_nan=True)), max_size=3),
        st.text(max_size=3),
        st.just(((0.0, 1.0), (1.0, 1.0))),
    ),
    points=st.one_of(st.integers(-3, 1), st.integers(51, 10**6), st.floats(), st.text(max_size=2)),
)
def test_a_bad_span_or_number_of_points_is_one_line(span, points):
    box = None
    try:
        box = np.asarray(span, dtype=float)
    except ValueError:
        pass
    good_span = (
        box is not None
        and box.shape == (2, 2)
        and np.all(np.isfinite(box))
        and np.all(box[:, 0] < box[:, 1])
    )
    with pytest.raises(sj.ConfigError, match="span" if not good_span else "points") as error:
        plot.phase_portrait(vdp_scenario(), span=span, points=points)
    assert "\n" not in str(error.value)


def test_a_one_state_plant_or_no_scenario_is_one_line():
    tank = sj.load_scenario(EXAMPLES / "conical_tank_leak.toml")
    with pytest.raises(sj.ConfigError, match="needs a plant with two states or more"):
        plot.phase_portrait(tank)
    with pytest.raises(sj.ConfigError, match="expected a Scenario"):
        plot.phase_portrait("examples/van_der_pol_tracking.toml")
    with pytest.raises(sj.ConfigError, match="missing gains k"):
        plot.phase_portrait(vdp_scenario(), gains={k: v for k, v in GAINS.items() if k != "k"})
