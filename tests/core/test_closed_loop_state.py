"""The closed loop's structure: each owner's state (the controller's pytree, the actuator's)
laid out in one vector, integrated in continuous mode and updated at the samples in sampled
mode; laws without state add nothing; the actuator's lag, rate limit and deadband."""

import math
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._spec.errors import ConfigError
from smcjax._spec.schema.actuator import parse_actuator
from smcjax.control import AbstractController, error_signals
from smcjax.control.base import controller_entry
from smcjax.plants import DoubleIntegrator
from smcjax.signals import ConstantReference, NoDisturbance

ROOT = Path(__file__).resolve().parents[2]
T1, DT = 1.0, 0.01


class Constant(AbstractController):
    """u = u0 with a two-part state: a clock c' = 1 and a decay {"b": b' = -b}, b(0) = 1."""

    name = "constant_with_state"
    gain_names = ("u0",)
    positive_gains = ()
    relative_degrees = (2,)
    default_gains = {"u0": 1.0}
    state_names: ClassVar[tuple[str, ...]] = ("clock", "decay")
    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def init_state(self):
        return (jnp.zeros(()), {"b": jnp.ones(())})

    def state_rate(self, sig, s, state, gains):
        return (jnp.ones_like(sig.e), {"b": -state[1]["b"]})

    def surface(self, sig, state, gains):
        return sig.e

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        return gains["u0"] + 0.0 * sig.e, sig.e


def _loop(controller, actuator=None, u_limit=math.inf):
    return sj.ClosedLoop(
        DoubleIntegrator(),
        controller,
        ConstantReference(0.0),
        NoDisturbance(),
        u_limit=u_limit,
        actuator=actuator,
    )


def _run(system, gains, mode="continuous", t1=T1, dt=DT):
    sample = {"sample_time": 0.05} if mode == "sampled" else {}
    config = sj.SimulationConfig(t1=t1, dt=dt, mode=mode, **sample)
    params = system.plant.default_params()
    gains = {k: jnp.asarray(v) for k, v in gains.items()}
    return sj.simulate(system, gains, params, (0.0, 0.0), config)


def test_a_pytree_state_is_integrated_in_continuous_mode():
    sol = _run(_loop(Constant()), {"u0": 1.0})
    ts, state = np.asarray(sol.ts), np.asarray(sol.controller_state)
    assert state.shape == (ts.size, 2)
    np.testing.assert_allclose(state[:, 0], ts, rtol=0, atol=1e-12)
    # RK4 of b' = -b: a local error of O(dt^5), so 1e-9 over the run.
    np.testing.assert_allclose(state[:, 1], np.exp(-ts), rtol=0, atol=1e-9)
    # The plant under u = 1: y = t^2 / 2 exactly (RK4 integrates a quadratic exactly).
    np.testing.assert_allclose(np.asarray(sol.states)[:, 0], ts**2 / 2, rtol=0, atol=1e-12)


def test_a_pytree_state_is_updated_at_the_samples_in_sampled_mode():
    """Forward Euler at each sample (b_(k+1) = (1 - T_s) b_k), held between samples."""
    sol = _run(_loop(Constant()), {"u0": 1.0}, mode="sampled")
    state = np.asarray(sol.controller_state)[:-1].reshape(-1, 5, 2)
    assert np.all(state == state[:, :1])
    k = np.arange(state.shape[0])
    np.testing.assert_allclose(state[:, 0, 0], 0.05 * k, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state[:, 0, 1], 0.95**k, rtol=1e-12, atol=0)


def test_a_law_without_state_adds_no_component():
    system = _loop(sj.control.SMC())
    assert system.layout.size == 2
    assert system.initial_state(jnp.array([1.0, 0.0])).shape == (2,)
    sol = _run(system, {"lam": 2.0, "k": 5.0, "eps": 1.0})
    assert np.asarray(sol.controller_state).shape == (np.asarray(sol.ts).size, 0)


def test_the_integral_laws_keep_their_integral_right_after_the_plant_state():
    system = _loop(sj.control.PIDSMC())
    assert system.layout.size == 3 and sj.control.PIDSMC.state_names == ("I",)
    assert sj.control.SuperTwisting.state_names == ("v",)


def test_a_user_law_must_name_each_state_component():
    class Unnamed(Constant):
        state_names: ClassVar[tuple[str, ...]] = ("clock",)

    with pytest.raises(ConfigError, match="2 components but state_names names 1"):
        controller_entry(Unnamed, "my_laws:Unnamed")


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_a_first_order_lag_delays_the_command(mode):
    """a' = (u - a) / tau from a(0) = 0 under u = 1: a = 1 - exp(-t / tau) to RK4's accuracy
    (the actuator is continuous in sampled mode too), and the plant receives a."""
    tau = 0.2
    sol = _run(_loop(Constant(), sj.Actuator(lag=tau, step=DT)), {"u0": 1.0}, mode=mode)
    ts, a = np.asarray(sol.ts), np.asarray(sol.actuator_state)[:, 0]
    # RK4's error on exp(-t / tau): (dt / tau)^5 / 120 per step, 5e-8 over the run.
    rk4_error = (DT / tau) ** 5 / 120 * (T1 / DT)
    np.testing.assert_allclose(a, 1.0 - np.exp(-ts / tau), rtol=0, atol=rk4_error)
    # y'' = a: y = t^2/2 - tau t + tau^2 (1 - exp(-t/tau)).
    y = ts**2 / 2 - tau * ts + tau**2 * (1.0 - np.exp(-ts / tau))
    np.testing.assert_allclose(np.asarray(sol.states)[:, 0], y, rtol=0, atol=rk4_error)
    assert np.all(np.asarray(sol.u) == 1.0)  # the trace's u is the command


def test_a_rate_limit_ramps_the_output():
    """With a rate limit R and no lag the output ramps at R while the command is more than
    R dt away, then settles on it (a lag of time constant dt) without overshoot."""
    sol = _run(_loop(Constant(), sj.Actuator(rate_limit=2.0, step=DT)), {"u0": 1.0})
    ts, a = np.asarray(sol.ts), np.asarray(sol.actuator_state)[:, 0]
    ramp = ts <= 0.48 + 1e-9
    np.testing.assert_allclose(a[ramp], 2.0 * ts[ramp], rtol=0, atol=1e-12)
    assert np.all(np.diff(a) >= 0) and np.all(a <= 1.0)
    assert np.all(np.abs(a[ts >= 0.6] - 1.0) < 1e-3)


@given(u=st.floats(-10, 10), band=st.floats(0, 5))
@settings(max_examples=50, deadline=None)
def test_the_deadband_removes_its_half_width(u, band):
    out = float(sj.Actuator(deadband=band).output(jnp.asarray(u), ()))
    expected = 0.0 if abs(u) <= band else u - band * math.copysign(1.0, u)
    assert out == pytest.approx(expected, abs=1e-12)


def test_actuator_table_from_a_scenario():
    scenario = sj.load_scenario(ROOT / "examples" / "van_der_pol_tracking.toml")
    data = scenario.to_dict()
    data["actuator"] = {"lag": 0.01, "deadband": 0.5}
    with_lag = sj.scenario_from_dict(data)
    assert with_lag.to_dict()["actuator"] == {"lag": 0.01, "deadband": 0.5}
    system, *_ = sj.build_closed_loop(with_lag)
    assert system.actuator == sj.Actuator(lag=0.01, deadband=0.5, step=scenario.simulation.dt)
    assert sj.build_closed_loop(scenario)[0].actuator is None


_NOT_NUMBERS = st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2))


@given(
    table=st.one_of(
        st.fixed_dictionaries({"lag": st.one_of(_NOT_NUMBERS, st.floats(max_value=0.0049))}),
        st.fixed_dictionaries(
            {"rate_limit": st.one_of(_NOT_NUMBERS, st.floats(max_value=0.0), st.just(math.inf))}
        ),
        st.fixed_dictionaries({"deadband": st.one_of(_NOT_NUMBERS, st.floats(max_value=-1e-300))}),
        st.dictionaries(
            st.text(min_size=1, max_size=8).filter(
                lambda k: k not in ("lag", "rate_limit", "deadband")
            ),
            st.floats(0.1, 1.0),
            min_size=1,
            max_size=2,
        ),
    )
)
@settings(max_examples=150, deadline=None)
def test_bad_actuator_tables_are_one_line(table):
    with pytest.raises(ConfigError) as info:
        parse_actuator(table, dt=0.01, solver="rk4")
    message = str(info.value)
    assert "\n" not in message and "actuator" in message
