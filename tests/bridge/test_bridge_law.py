"""The NumPy PI-SMC law (5.8)-(5.9): formula, anti-windup, safe output, bumpless start."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smcjax._spec.tank import MODEL_LEVEL_FLOOR
from smcjax.bridge import PiSmcGains, PiSmcLaw, PiSmcSettings, TankParams, surface_area

RIG = TankParams(F_in_max=416.6667)
GAINS = PiSmcGains(Kp=10.0, Ki=2.0, k=5.0, ksc=1.5)


def law(**kwargs) -> PiSmcLaw:
    kwargs.setdefault("settings", PiSmcSettings(alpha=0.5, switching="sat", boundary=0.5))
    return PiSmcLaw(kwargs.pop("gains", GAINS), plant=kwargs.pop("plant", RIG), **kwargs)


def test_one_sample_is_the_printed_formula():
    controller = law()
    controller.reset(integral=-0.4)
    h, r = 29.9, 30.0
    e = r - h
    s = GAINS.Kp * e + GAINS.Ki * -0.4
    sw = max(-1.0, min(1.0, s / 0.5))
    a = (GAINS.Ki * e + GAINS.k * s + GAINS.ksc * abs(s) ** 0.5 * sw) / GAINS.Kp
    expected = surface_area(h, RIG) * a + RIG.discharge * math.sqrt(h)
    u = controller(h, r)
    assert controller.last.u_raw == pytest.approx(expected, rel=1e-14)
    assert 0.0 < expected < RIG.F_in_max and u == pytest.approx(expected)
    assert controller.last.s == pytest.approx(s)
    assert controller.integral == pytest.approx(-0.4 + 0.1 * e)


@pytest.mark.parametrize("switching", ["sign", "sat", "tanh"])
def test_switching_functions(switching):
    controller = law(settings=PiSmcSettings(switching=switching, boundary=0.5))
    big = controller.reaching(10.0) - 5.0 * 10.0
    assert big == pytest.approx(1.5 * math.sqrt(10.0), rel=1e-3)
    assert controller.reaching(0.0) == 0.0
    assert controller.reaching(-2.0) == -controller.reaching(2.0)


def test_anti_windup_freezes_the_integral_only_when_pushing_into_a_limit():
    controller = law()
    controller(5.0, 30.0)  # far below the set-point: u_raw > F_in_max, e > 0
    assert controller.last.u_raw > RIG.F_in_max and controller.last.frozen
    assert controller.integral == 0.0
    controller(50.0, 30.0)  # far above: u_raw < 0, e < 0
    assert controller.last.u_raw < 0.0 and controller.last.u == 0.0 and controller.last.frozen
    assert controller.integral == 0.0
    controller(30.05, 30.0)  # inside the limits: integrates
    assert 0.0 < controller.last.u_raw < RIG.F_in_max and not controller.last.frozen
    assert controller.integral == pytest.approx(0.1 * -0.05)


def test_u_limit_and_output_limits():
    controller = law(settings=PiSmcSettings(boundary=0.5, u_limit=200.0))
    assert controller.output_limits == (0.0, 200.0)
    assert controller(5.0, 30.0) == 200.0
    controller.output_limits = (10.0, 50.0)
    assert controller(50.0, 30.0) == 10.0


@pytest.mark.parametrize("level", [math.nan, math.inf])
def test_a_non_finite_reading_gives_the_safe_output_and_keeps_the_integral(level):
    controller = law()
    controller.reset(1.5)
    assert controller(level, 30.0) == 0.0
    assert not controller.last.finite and controller.integral == 1.5


def test_a_non_finite_law_output_never_leaves_the_law():
    controller = law(gains=PiSmcGains(Kp=10.0, Ki=2.0, k=1e308, ksc=0.0))
    assert controller(20.0, 30.0) == 0.0
    assert not controller.last.finite and math.isinf(controller.last.u_raw)


def test_an_empty_tank_needs_the_model_floor():
    # (5.9) at h = 0 is u = A(0) a* + discharge sqrt(0) = 0 whatever s: the thesis's law can
    # never refill an emptied tank. The floor keeps the model terms finite and non-zero.
    exact = law(model_level_floor=0.0)
    assert exact(0.0, 30.0) == 0.0
    floored = law()  # the default floor, the JAX core's (smcjax._spec.tank)
    assert floored.model_level_floor == MODEL_LEVEL_FLOOR == 1.0
    assert floored(0.0, 30.0) > RIG.discharge
    assert floored(20.0, 30.0) == exact(20.0, 30.0)  # no change above the floor


def test_reset():
    controller = law()
    controller(29.0, 30.0)
    controller.reset()
    assert controller.integral == 0.0 and controller.last is None


def _first_output_matches(controller, level, setpoint, output, switching):
    first = controller(level, setpoint)
    if switching == "sign":
        # sign jumps by 2 ksc |s|^alpha at s = 0: the output is matched up to that jump.
        jump = surface_area(level, RIG) * 2.0 * GAINS.ksc / GAINS.Kp
        return abs(first - output) <= jump + 1e-6 * RIG.F_in_max
    return first == pytest.approx(output, abs=1e-6 * RIG.F_in_max)


@settings(max_examples=60, deadline=None)
@given(
    level=st.floats(2.0, 60.0),
    setpoint=st.floats(1.0, 55.0),
    output=st.floats(0.0, 416.6667),
    switching=st.sampled_from(["sat", "tanh", "sign"]),
    alpha=st.floats(0.0, 1.5),
)
def test_bumpless_start_is_exact_inside_the_integral_range_and_bounded_outside(
    level, setpoint, output, switching, alpha
):
    controller = law(settings=PiSmcSettings(alpha=alpha, switching=switching, boundary=0.5))
    controller.bumpless(level, setpoint, output)
    low, high = controller.integral_range(setpoint)
    assert low <= controller.integral <= high
    if low < controller.integral < high:  # not clipped: the output is taken over exactly
        assert _first_output_matches(controller, level, setpoint, output, switching)


@settings(max_examples=60, deadline=None)
@given(
    setpoint=st.floats(5.0, 55.0),
    share=st.floats(0.02, 0.98),
    switching=st.sampled_from(["sat", "tanh", "sign"]),
)
def test_taking_over_a_running_loop_at_its_set_point_is_bumpless(setpoint, share, switching):
    # A loop holding the level on the set-point with the valve between its limits (whatever
    # leak it makes up): the exact bumpless integral is inside the range, never clipped.
    controller = law(settings=PiSmcSettings(alpha=0.5, switching=switching, boundary=0.5))
    output = share * RIG.F_in_max
    controller.bumpless(setpoint, setpoint, output)
    low, high = controller.integral_range(setpoint)
    assert low < controller.integral < high
    assert _first_output_matches(controller, setpoint, setpoint, output, switching)


def test_a_bumpless_start_from_a_closed_valve_cannot_wind_the_integral_up():
    # 20 cm below the set-point with the valve closed, the exact bumpless integral is
    # (s - Kp e) / Ki with Kp e = 200: about -100, which would hold the valve shut for many
    # seconds. Clipped to the range it is I_min, and the first sample opens the valve.
    controller = law()
    low, high = controller.integral_range(30.0)
    assert low < 0.0 < high
    assert controller.bumpless(10.0, 30.0, 0.0) == low
    assert controller(10.0, 30.0) == RIG.F_in_max
    # I_min is where the integral alone closes the valve at the set-point.
    controller.reset(low)
    assert controller(30.0, 30.0) == pytest.approx(0.0, abs=1e-6 * RIG.F_in_max)


def test_bumpless_without_integral_action_starts_at_zero():
    controller = law(gains=PiSmcGains(Kp=10.0, Ki=0.0, k=5.0, ksc=1.5))
    assert controller.bumpless(20.0, 30.0, 100.0) == 0.0
