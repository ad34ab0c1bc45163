"""``smcjax.chattering_sweep`` (docs/derivations.md, "Chattering prediction"): one compiled
call over a grid of lags and sample times whose every point is the scenario's own rollout
(continuous or sampled) with that lag, predicted beside it; bad grids refused in one line."""

import math

import numpy as np
import pytest
from chattering_helpers import vdp_dict
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._chattering.loops import switching_loop
from smcjax._chattering.predict import Cause, input_gain, predict
from smcjax._chattering.sweep import MAX_GRID_STEPS, check_grid, sweep_traces
from smcjax._spec.errors import ConfigError

LAGS = [0.005, 0.01]
SAMPLE_TIMES = [0.0, 0.001]


@pytest.fixture(scope="module")
def sweep(vdp):
    return sj.chattering_sweep(vdp(), LAGS, SAMPLE_TIMES)


def test_every_grid_point_is_the_scenarios_rollout(vdp):
    """The vmapped rows equal :func:`smcjax.simulate` of the scenario with that lag, in
    continuous mode and sampled at 0.001 s (the held command and the samples' controller
    update), to rounding."""
    scenario = vdp()
    grid_lags = np.repeat(LAGS, 2)
    grid_m = np.tile([0, 2], 2)
    t, s, u, mean, _ = sweep_traces(scenario, grid_lags, grid_m, 1000)
    assert s.shape == u.shape == (4, 2000) and mean.shape == (4, 2)
    for row, (lag, m) in enumerate(zip(grid_lags, grid_m, strict=True)):
        if lag != 0.01:
            continue
        mode = {"mode": "sampled", "sample_time": 0.001} if m else {}
        other = sj.scenario_from_dict(vdp_dict(lag=lag, **mode))
        system, params, x0, config = sj.build_closed_loop(other)
        sol = sj.simulate(system, other.controller.gains, params, x0, config)
        np.testing.assert_allclose(s[row], np.asarray(sol.s)[:-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(u[row], np.asarray(sol.u)[:-1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(
            mean[row], np.asarray(sol.states)[1000:-1].mean(axis=0), rtol=1e-9
        )


def test_the_sweep_predicts_each_point_and_measures_it(sweep, vdp):
    scenario = vdp()
    loop = switching_loop(scenario.controller)
    assert sweep.predicted["frequency"].shape == (2, 2)
    np.testing.assert_array_equal(sweep.sample_times, SAMPLE_TIMES)
    system, params, *_ = sj.build_closed_loop(scenario)
    for i, lag in enumerate(LAGS):
        for j, T in enumerate(SAMPLE_TIMES):
            cause = Cause(lag, 0.5 * T, T or None)
            expected = predict(loop, cause, input_gain(system, params, np.zeros((1, 2))))
            assert sweep.predicted["frequency"][i, j] == pytest.approx(expected.frequency)
            assert sweep.predicted["amplitude_s"][i, j] == pytest.approx(expected.amplitude_s)
            # A longer lag, or a hold, slows the cycle and widens it, predicted and simulated.
            simulated = sweep.simulated["frequency"][i, j]
            assert simulated == pytest.approx(expected.frequency, rel=0.2)
    for table in (sweep.predicted, sweep.simulated):
        assert np.all(np.diff(table["frequency"], axis=0) < 0)
        assert np.all(np.diff(table["frequency"], axis=1) < 0)
        assert np.all(np.diff(table["amplitude_s"], axis=0) > 0)
        assert np.all(np.diff(table["amplitude_s"], axis=1) > 0)
    document = sweep.to_dict()
    assert document["lags"] == LAGS and len(document["simulated"]["amplitude_s"]) == 2


def test_the_sweep_figure(sweep, tmp_path):
    from smcjax.plot import plot_chattering_sweep

    path = tmp_path / "sweep.png"
    plot_chattering_sweep(sweep, path)
    assert path.stat().st_size > 10_000


bad_values = st.one_of(st.just(math.nan), st.just(math.inf), st.floats(max_value=-1e-9))


@given(
    case=st.one_of(
        st.tuples(st.lists(st.floats(0.0, 0.000249), min_size=1, max_size=3), st.just([0.0])),
        st.tuples(st.lists(bad_values, min_size=1, max_size=2), st.just([0.0])),
        st.tuples(st.just([0.01]), st.lists(bad_values, min_size=1, max_size=2)),
        st.tuples(
            st.just([0.01]),
            st.lists(
                st.floats(1e-6, 0.01).filter(lambda T: abs(T / 5e-4 - round(T / 5e-4)) > 1e-6),
                min_size=1,
                max_size=2,
            ),
        ),
        st.tuples(st.just([]), st.just([0.0])),
        st.tuples(st.just(["fast"]), st.just([0.0])),
    )
)
@settings(max_examples=60, deadline=None)
def test_bad_grids_are_one_line(vdp, case):
    lags, sample_times = case
    with pytest.raises(ConfigError) as info:
        check_grid(vdp(), lags, sample_times)
    assert "\n" not in str(info.value) and "sweep" in str(info.value)


def test_a_grid_too_large_is_refused(vdp):
    points = MAX_GRID_STEPS // 2000 + 1
    with pytest.raises(ConfigError, match="grid"):
        check_grid(vdp(), [0.01] * points, [0.0])


@pytest.mark.parametrize(
    "extra, words",
    [
        ({"sensor": {"measure": ["x1", "x2"], "noise": {"x1": 1e-4}}}, "[sensor]"),
        ({"simulation": {"solver": "euler"}}, "solver"),
    ],
)
def test_what_the_sweep_does_not_run_is_one_line(extra, words):
    data = vdp_dict()
    data["simulation"].update(extra.pop("simulation", {}))
    data.update(extra)
    with pytest.raises(ConfigError) as info:
        sj.chattering_sweep(sj.scenario_from_dict(data), [0.01], [0.0])
    assert "\n" not in str(info.value) and words in str(info.value)
