"""``smcjax.identify``: parameters recovered from noisy synthetic logs within their standard
errors (the tank and Van der Pol, of relative degree 2), the issue's done-when case, the log
formats, undetermined parameters, optima on a bound, the quality of a fit (good fits pass it,
the reported bad ones fail it), and the refusals of bad logs (hypothesis families)."""

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from identify_logs import (
    TANK_START,
    TANK_TRUTH,
    VDP_TRUTH,
    tank_log,
    tank_scenario,
    vdp_log,
    vdp_scenario,
    write_csv,
)

import smcjax as sj
from smcjax._identify import AT_BOUND, UNDETERMINED, ExperimentLog, read_log
from smcjax._spec.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
HYPOTHESIS = settings(
    max_examples=30,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
TANK = sj.scenario_from_dict(tank_scenario())


def _log(t, u, y, source="synthetic"):
    return ExperimentLog(t=t, u=u, y=y, columns=("t", "u", "y"), kind="columns", source=source)


def _z_scores(result, truth):
    return np.array([(result.params[n] - v) / result.stderr[n] for n, v in truth.items()])


def test_tank_parameters_recovered_within_their_standard_errors():
    """Eight noise seeds: every estimate within 3.5 standard errors of the truth, and the
    standard errors the right size (mean squared z-score near 1, not merely large)."""
    scores = []
    for seed in range(8):
        t, u, y, _ = tank_log(seed=seed, duration=60.0)
        result = sj.identify(TANK, _log(t, u, y), "R,discharge")
        assert not result.undetermined and not result.at_bound
        assert result.rmse == pytest.approx(0.02, rel=0.2)  # the noise level
        # A right model: residuals the size of the noise and white, no warning.
        assert not result.quality.poor, result.quality.warning()
        assert result.quality.noise == pytest.approx(0.02, rel=0.2)
        scores.extend(_z_scores(result, TANK_TRUTH))
    scores = np.array(scores)
    assert np.all(np.abs(scores) < 3.5), scores
    assert 0.3 < np.mean(scores**2) < 2.5, scores


def test_done_when_case_tank_log_of_300_s():
    """Issue 11: 0.1 s samples (with the loop's jitter), 0.02 cm noise, 300 s of varied
    inflow; R and the discharge coefficient within 2 % from Table 5.1's values, their
    standard errors covering the truth."""
    t, u, y, _ = tank_log(seed=11, duration=300.0, jitter=0.005)
    result = sj.identify(TANK, _log(t, u, y), ["R", "discharge"])
    assert result.start == {"R": TANK_START["R"], "discharge": TANK_START["discharge"]}
    for name, truth in TANK_TRUTH.items():
        assert abs(result.params[name] - truth) < 0.02 * truth
        assert abs(result.params[name] - truth) < 3.0 * result.stderr[name]
    assert result.fitted_scenario.plant.params["R"] == result.params["R"]
    assert not result.quality.poor, result.quality.warning()


@pytest.mark.parametrize("fit_x0", [False, True])
def test_van_der_pol_relative_degree_2(fit_x0):
    """Only x1 is measured; x2(0) is the scenario's (right) or fitted from a wrong start."""
    true_x0 = (0.5, 0.8) if fit_x0 else (0.5, 0.0)
    scenario = sj.scenario_from_dict(vdp_scenario(x0=(0.5, 0.0)))
    scores = []
    for seed in range(3):
        t, u, y = vdp_log(seed=seed, x0=true_x0)
        result = sj.identify(scenario, _log(t, u, y), "a,mu", fit_x0=fit_x0)
        truth = {n: VDP_TRUTH[n] for n in ("a", "mu")}
        if fit_x0:
            truth.update({"x0.x1": true_x0[0], "x0.x2": true_x0[1]})
            assert set(result.params) == {"a", "mu", "x0.x1", "x0.x2"}
        else:
            assert set(result.params) == {"a", "mu"}
        scores.extend(_z_scores(result, truth))
        assert result.rmse == pytest.approx(0.01, rel=0.25)
        assert not result.quality.poor, result.quality.warning()
    assert np.all(np.abs(np.array(scores)) < 3.5), scores


def test_parameters_the_data_cannot_separate_are_undetermined():
    """The level depends on R and H only through R/H: neither has a standard error."""
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    result = sj.identify(TANK, _log(t, u, y), "R,H,discharge")
    assert result.undetermined == ("R", "H")
    assert result.stderr["R"] == UNDETERMINED == result.stderr["H"]
    assert isinstance(result.stderr["discharge"], float)
    assert result.correlation["R"]["discharge"] is None
    doc = result.to_json()
    assert doc["stderr"]["H"] == "undetermined"
    # The fit still matches the data: the ratio R/H is the truth's.
    assert result.params["R"] / result.params["H"] == pytest.approx(18.4 / 70.0, rel=1e-3)


def test_log_scale_and_explicit_bounds_reach_the_same_optimum():
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    linear = sj.identify(TANK, _log(t, u, y), "R,discharge")
    logarithmic = sj.identify(
        TANK, _log(t, u, y), "R,discharge", log_scale=True, bounds={"R": (5.0, 40.0)}
    )
    assert logarithmic.bounds["R"] == (5.0, 40.0)
    assert logarithmic.bounds["discharge"] == (5.5, 550.0)
    for name in ("R", "discharge"):
        assert logarithmic.params[name] == pytest.approx(linear.params[name], rel=1e-6)
        assert logarithmic.stderr[name] == pytest.approx(linear.stderr[name], rel=1e-3)


def test_a_fit_that_does_not_converge_is_refused():
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    with pytest.raises(ConfigError, match="did not converge in 1 Levenberg-Marquardt"):
        sj.identify(TANK, _log(t, u, y), "R,discharge", max_steps=1)


# ------------------------------------------------------------ bounds, insensitive parameters
@settings(max_examples=4, deadline=None, database=None)
@given(st.floats(12.5, 18.2))
def test_an_optimum_beyond_the_box_is_held_on_its_bound(upper):
    """The truth (R = 18.4) above the box of R (from a start of 12): the fit succeeds with R
    held on its upper bound, reported there (no standard error), the others fitted with it
    held."""
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    scenario = sj.scenario_from_dict(tank_scenario(R=12.0))
    result = sj.identify(scenario, _log(t, u, y), "R,discharge", bounds={"R": (10.0, upper)})
    assert result.at_bound == ("R",)
    assert result.params["R"] == upper
    assert result.stderr["R"] == AT_BOUND and isinstance(result.stderr["discharge"], float)
    assert result.correlation["discharge"]["R"] is None
    assert result.quality.poor and result.quality.at_bound == {"R": ("upper", upper)}
    assert f"R held on its upper bound {upper:g}" in result.quality.warning()
    assert result.to_json()["stderr"]["R"] == "at bound"


def test_an_optimum_below_the_box_is_held_on_its_lower_bound():
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    scenario = sj.scenario_from_dict(tank_scenario(discharge=70.0))
    result = sj.identify(scenario, _log(t, u, y), "R,discharge", bounds={"discharge": (62, 90)})
    assert result.at_bound == ("discharge",) and result.params["discharge"] == 62.0
    assert result.quality.at_bound == {"discharge": ("lower", 62.0)}


def test_an_optimum_inside_the_box_is_not_held():
    """The truth inside a box whose bound is near it: free, as without the bound."""
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    free = sj.identify(TANK, _log(t, u, y), "R,discharge")
    boxed = sj.identify(TANK, _log(t, u, y), "R,discharge", bounds={"R": (10.0, 18.6)})
    assert not boxed.at_bound and not boxed.quality.poor
    assert boxed.params["R"] == pytest.approx(free.params["R"], rel=1e-7)


def test_a_constant_input_at_equilibrium_leaves_r_undetermined():
    """At equilibrium the level does not depend on R (the area only sets how fast it moves):
    R is undetermined and kept at its start, the discharge coefficient is fitted."""
    rng = np.random.default_rng(0)
    t = np.arange(200) * 0.1
    u = np.full(t.size, TANK_START["discharge"] * np.sqrt(20.0))
    y = 20.0 + rng.normal(0.0, 0.02, t.size)
    scenario = sj.scenario_from_dict(tank_scenario(x0=20.0))
    result = sj.identify(scenario, _log(t, u, y), "R,discharge")
    assert result.undetermined == ("R",) and result.stderr["R"] == UNDETERMINED
    assert 0.0 <= result.insensitive["R"] < 1.0
    assert result.params["R"] == TANK_START["R"]
    error = result.params["discharge"] - TANK_START["discharge"]
    assert abs(error) < 3.0 * result.stderr["discharge"]
    assert not result.at_bound and not result.quality.poor


# -------------------------------------------------------------------------- fit quality
def test_an_unmodelled_leak_is_a_poor_fit():
    """The reported case: the rig's outflow is 66 sqrt(h), the model's 55 sqrt(h), and only R
    is fitted. R comes out wrong with a small standard error; the quality says why."""
    t, u, y, _ = tank_log(seed=0, duration=20.0, truth={"discharge": 66.0})
    result = sj.identify(TANK, _log(t, u, y), "R")
    assert abs(result.params["R"] - TANK_TRUTH["R"]) > 5.0 * result.stderr["R"]
    quality = result.quality
    assert quality.poor and not quality.noise_given
    assert quality.rmse_over_noise > quality.rmse_over_noise_limit
    assert abs(quality.lag1) > quality.lag1_limit
    warning = quality.warning()
    assert "\n" not in warning and "times the noise" in warning and "not white" in warning
    assert result.to_json()["quality"]["poor"] is True


def test_a_given_noise_level_judges_the_residuals():
    t, u, y, _ = tank_log(seed=0, duration=20.0)
    right = sj.identify(TANK, _log(t, u, y), "R,discharge", noise=0.02)
    assert right.quality.noise_given and right.quality.noise == 0.02
    assert right.quality.rmse_over_noise == pytest.approx(1.0, rel=0.2)
    assert not right.quality.poor
    smaller = sj.identify(TANK, _log(t, u, y), "R,discharge", noise=0.002)
    assert smaller.params == right.params  # the noise level judges the fit, not changes it
    assert smaller.quality.poor and "(given; limit 2)" in smaller.quality.warning()


@HYPOTHESIS
@given(st.sampled_from([0.0, -0.02, float("nan"), float("inf"), -float("inf")]))
def test_a_noise_level_that_is_no_positive_number_is_refused(noise):
    t, u, y, _ = tank_log(seed=0, duration=2.0)
    with pytest.raises(ConfigError, match="the noise level must be a positive number") as info:
        sj.identify(TANK, _log(t, u, y), "R", noise=noise)
    assert "\n" not in str(info.value)


def test_the_van_der_pol_example_of_the_help_is_a_poor_fit(tmp_path):
    """`smcjax identify --help`'s Van der Pol line on a trace of the shipped tracking example:
    its disturbance (10 sin t) moved the plant and is not replayed, so the replay runs off to
    the limit cycle; the fit is wrong and the quality says so."""
    from smcjax._cli._output import write_trace_csv

    scenario = sj.load_scenario(ROOT / "examples" / "van_der_pol_tracking.toml").replace(t1=4.0)
    system, params, x0, config = sj.build_closed_loop(scenario)
    solution = sj.simulate(system, scenario.controller.gains, params, x0, config)
    path = tmp_path / "trace.csv"
    write_trace_csv(path, system, solution)
    result = sj.identify(scenario, path, "a,mu", fit_x0=True)
    quality = result.quality
    assert quality.poor and quality.rmse_over_noise > 100 and abs(quality.lag1) > 0.9


def test_simulate_trace_is_read_and_its_parameters_recovered_exactly(tmp_path):
    """A sampled-mode trace holds u between grid points: the replay is the same RK4."""
    from smcjax._cli._output import write_trace_csv

    data = tank_scenario(x0=10.0, discharge=60.0)
    data["simulation"].update(t1=20.0, dt=0.02, sample_time=0.02)
    truth = sj.scenario_from_dict(data)
    system, params, x0, config = sj.build_closed_loop(truth)
    solution = sj.simulate(system, truth.controller.gains, params, x0, config)
    path = tmp_path / "trace.csv"
    write_trace_csv(path, system, solution)
    data["plant"]["params"]["discharge"] = 50.0
    result = sj.identify(sj.scenario_from_dict(data), path, "discharge")
    assert result.log.kind == "simulate"
    assert result.log.columns == ("t", "u", "h")
    assert result.params["discharge"] == pytest.approx(60.0, rel=1e-8)
    # Residuals at the rounding level: nothing to judge, no warning.
    assert result.quality.exact and not result.quality.poor


def test_tank_run_log_columns_and_its_closing_safe_stop_row(tmp_path):
    t, u, y, _ = tank_log(seed=0, duration=5.0)
    nan = float("nan")
    path = tmp_path / "run.csv"
    write_csv(
        path,
        {
            "k": np.arange(t.size + 1),
            "t_actual_s": [*t, t[-1] + 0.1],
            "level_cm": [*y, nan],
            "u_cmd_cm3s": [*u, 0.0],
            "status": ["ok"] * t.size + ["safe_stop"],
        },
    )
    log = read_log(path)
    assert log.kind == "tank run" and len(log) == t.size
    np.testing.assert_array_equal(log.y, y)


def test_fitted_toml_is_the_input_with_the_fitted_params(tmp_path):
    source = tmp_path / "tank.toml"
    source.write_text(
        "# a comment\n[plant]\nname = 'conical_tank'\n"
        "params = { F_in_max = 416.667 }\nscale = { R = 1.1, H = 1.0 }\n"
        "[controller]\nname = 'pi_smc'\ngains = { Kp = 10.0, Ki = 2.0, k = 5.0, ksc = 1.5 }\n"
        "boundary = 0.5\n[reference]\nkind = 'constant'\nvalue = 30.0\n"
        "[simulation]\nt1 = 100.0\ndt = 0.02\nx0 = [20.0]\n"
    )
    scenario = sj.load_scenario(source)
    assert scenario.plant.parameters().R == pytest.approx(17.5 * 1.1)  # the start
    t, u, y, _ = tank_log(seed=1, duration=60.0)
    result = sj.identify(scenario, _log(t, u, y), "R,discharge")
    out = result.write_toml(tmp_path / "FITTED.toml")
    fitted = sj.load_scenario(out)
    assert fitted.plant.params["R"] == result.params["R"]
    assert fitted.plant.scale == {"H": 1.0}  # the fitted value is the plant's, unscaled
    assert fitted.plant.parameters().R == result.params["R"]
    assert fitted.plant.params["F_in_max"] == 416.667
    assert fitted.controller == scenario.controller
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fit": "R,radius"}, "unknown conical_tank parameter 'radius'; valid: R, H"),
        ({"fit": "R,R"}, "named twice"),
        ({"fit": "leak"}, "give --bounds leak=LO:HI"),
        ({"fit": "R", "bounds": {"R": (1.0, 10.0)}}, "outside its bounds"),
        ({"fit": "R", "bounds": {"H": (1.0, 10.0)}}, "not fitted"),
        ({"fit": "R", "log_scale": ["H"]}, "not fitted"),
        ({"fit": "R", "bounds": {"R": (-1.0, 30.0)}, "log_scale": True}, "positive lower"),
    ],
)
def test_bad_requests_are_one_line_errors(kwargs, message):
    t, u, y, _ = tank_log(seed=0, duration=2.0)
    fit = kwargs.pop("fit")
    with pytest.raises(ConfigError, match=message) as info:
        sj.identify(TANK, _log(t, u, y), fit, **kwargs)
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------ mutated logs (hypothesis)
_GOOD = tank_log(seed=3, duration=3.0)[:3]
_N = _GOOD[0].size
_rows = st.integers(min_value=0, max_value=_N - 1)
_columns = st.sampled_from(["time", "inflow", "level"])
_words = st.text(alphabet="abcdxyz!#", min_size=1, max_size=6)


def _identify_columns(columns: dict):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "log.csv"
        write_csv(path, columns)
        return sj.identify(
            TANK,
            path,
            "R,discharge",
            time_column="time",
            input_column="inflow",
            output_column="level",
        )


def _columns_of(t, u, y):
    return {"time": list(t), "inflow": list(u), "level": list(y)}


def _refused(columns, *fragments):
    with pytest.raises(ConfigError) as info:
        _identify_columns(columns)
    text = str(info.value)
    assert "\n" not in text
    for fragment in fragments:
        assert fragment in text, text


@HYPOTHESIS
@given(_columns)
def test_a_missing_column_is_named(column):
    columns = _columns_of(*_GOOD)
    del columns[column]
    _refused(columns, f"column {column!r}", "columns: ")


@HYPOTHESIS
@given(_rows, _columns, _words)
def test_a_non_numeric_cell_names_its_line(row, column, word):
    columns = _columns_of(*_GOOD)
    columns[column][row] = word
    _refused(columns, f"line {row + 2}", f"column {column!r} is not a number")


@HYPOTHESIS
@given(_rows, _columns, st.sampled_from(["nan", "NaN", "inf", "-inf"]))
def test_nan_in_the_log_names_its_line(row, column, text):
    columns = _columns_of(*_GOOD)
    columns[column][row] = text
    _refused(columns, f"line {row + 2}", "NaN or infinite")


@HYPOTHESIS
@given(st.integers(min_value=1, max_value=_N - 1), st.floats(0.0, 10.0))
def test_time_that_does_not_increase_names_its_line(row, back):
    columns = _columns_of(*_GOOD)
    columns["time"][row] = columns["time"][row - 1] - back
    _refused(columns, f"line {row + 2}", "does not increase")


@HYPOTHESIS
@given(st.integers(min_value=1, max_value=3))
def test_fewer_samples_than_unknowns(rows):
    t, u, y = (v[:rows] for v in _GOOD)
    _refused(_columns_of(t, u, y), f"{rows} sample")


@HYPOTHESIS
@given(st.sets(_rows, min_size=1, max_size=8), st.booleans())
def test_inputs_outside_the_plants_range_are_counted(rows, high):
    t, u, y = (np.array(v) for v in _GOOD)
    u[list(rows)] = 500.0 if high else -1.0  # F_in_max is 416.667
    _refused(_columns_of(t, u, y), f"{len(rows)} of {_N} input samples", "[0, 416.667]")


def test_no_columns_named_and_none_recognised(tmp_path):
    path = tmp_path / "log.csv"
    write_csv(path, _columns_of(*_GOOD))
    with pytest.raises(ConfigError, match="name its columns with --time, --input, --output"):
        sj.identify(TANK, path, "R")


def test_an_unreadable_log(tmp_path):
    with pytest.raises(ConfigError, match="cannot read log"):
        sj.identify(TANK, tmp_path / "absent.csv", "R")


@pytest.mark.parametrize(
    ("plant", "x0", "index"),
    [
        ("ConicalTank", [0.0], 0),  # an empty tank: the level's slope is probed elsewhere
        ("ConicalTank", [10.0], 0),
        ("CartPole", [0.0, 0.0, 0.1, 0.0], 2),
        ("VanDerPol", [0.5, 0.0], 0),
        ("InvertedPendulum", [0.05, 0.0], 0),
    ],
)
def test_the_measured_state_is_found_through_the_plant_interface(plant, x0, index):
    from smcjax._identify.replay import observed_component

    model = getattr(sj.plants, plant)()
    assert observed_component(model, model.default_params(), x0) == index
