"""Plants of relative degree 3 and 4: the output's derivatives a law reads
(``AbstractPlant.output_derivatives``), the reference's derivatives up to y_d^(r)
(``AbstractReference.derivatives``), ``ErrorSignals`` with e^(i), i < r, and the built-in
plant of relative degree 3, the DC motor whose armature current lags the voltage.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax import ConfigError
from smcjax._spec.registry import PLANTS
from smcjax.control import error_signals
from smcjax.plants.base import check_plant

T = jnp.asarray(0.83)


class OwnSine(sj.signals.AbstractReference):
    """A reference that gives only (y_d, y_d', y_d''): the rest comes from the default."""

    def __call__(self, t):
        t = jnp.asarray(t, dtype=float)
        return 0.3 + 0.5 * jnp.sin(1.7 * t), 0.85 * jnp.cos(1.7 * t), -1.445 * jnp.sin(1.7 * t)

    def settle_scale(self, y0, t1):
        return jnp.asarray(0.5)


@pytest.mark.parametrize(
    "reference",
    [
        sj.signals.SineReference(amplitude=0.5, omega=1.7, offset=0.3),
        sj.signals.ConstantReference(2.0),
        sj.signals.StepReference(0.0, 1.0, 0.5),
        OwnSine(),
    ],
    ids=["sine", "constant", "step", "own"],
)
def test_derivatives_up_to_order_2_are_the_references_own(reference):
    """Below order 3 ``derivatives`` is ``__call__`` itself (the laws of relative degree 1
    and 2 read exactly what they read before)."""
    for order in (0, 1, 2):
        got = reference.derivatives(T, order)
        assert len(got) == order + 1
        for a, b in zip(got, reference(T)[: order + 1], strict=True):
            assert float(a) == float(b)


def test_sine_derivatives_are_analytic_and_the_default_differentiates():
    """y_d^(n) = a w^n sin(w t + n pi/2) for the sine; a reference that gives only three
    derivatives gets the others by forward-mode differentiation, equal to rounding."""
    sine = sj.signals.SineReference(amplitude=0.5, omega=1.7, offset=0.3)
    analytic = [float(v) for v in sine.derivatives(T, 4)]
    expected = [0.3 + 0.5 * np.sin(1.7 * 0.83)] + [
        0.5 * 1.7**n * np.sin(1.7 * 0.83 + n * np.pi / 2) for n in range(1, 5)
    ]
    np.testing.assert_allclose(analytic, expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(
        [float(v) for v in OwnSine().derivatives(T, 4)], analytic, rtol=1e-13, atol=1e-15
    )
    for held in (sj.signals.ConstantReference(2.0), sj.signals.StepReference(0.0, 1.0, 0.5)):
        assert [float(v) for v in held.derivatives(T, 4)[1:]] == [0.0] * 4


class Chain(NamedTuple):
    b: float = 2.0


def chain_terms(x, p):
    return -x[0] + 0.0 * x[-1], p.b + 0.0 * x[0]


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_error_signals_read_the_chain_of_derivatives(r):
    """e^(i) = y_d^(i) - y^(i) for i < r from the normal-form state; ``errors`` is the chain
    (e,), (e, e'), (e, e', e'') ...; r <= 2 keeps no higher derivatives."""
    plant = sj.plants.ControlAffine(
        chain_terms, name=f"chain{r}", states=[f"y{i}" for i in range(r)], params=Chain(),
        x0=[0.0] * r,
    )  # fmt: skip
    reference = sj.signals.SineReference(amplitude=0.5, omega=1.7)
    x = jnp.asarray([0.1, -0.2, 0.3, -0.4][:r])
    sig = error_signals(T, x, plant, Chain(), reference)
    expected = [float(y - v) for y, v in zip(reference.derivatives(T, r), x, strict=False)]
    assert [float(v) for v in sig.errors] == expected
    assert len(sig.ref) == max(3, r + 1)
    assert sig.de is None if r == 1 else float(sig.de) == expected[1]
    assert len(sig.higher) == max(0, r - 2)


def test_control_affine_accepts_relative_degrees_1_to_4():
    """The normal form with up to four states; a given dynamics' first r states are the
    output's chain (the estimators' derivative map); degree 5, or above the number of
    states, is one line."""
    for r in (1, 2, 3, 4):
        plant = sj.plants.ControlAffine(
            chain_terms, name="c", states=[f"y{i}" for i in range(r)], params=Chain(),
            x0=[0.0] * r,
        )  # fmt: skip
        assert plant.relative_degree == r
        check_plant(plant, Chain(), (0.0,) * r, "c")
    given_dynamics = sj.plants.ControlAffine(
        chain_terms,
        name="c",
        states=["y", "v", "a", "q"],
        params=Chain(),
        x0=[0.0] * 4,
        relative_degree=3,
        dynamics=lambda t, x, u, p: jnp.stack([x[1], x[2], -x[0] + p.b * u, -x[3]]),
    )
    assert given_dynamics.state_derivatives() == {"v": "y", "a": "v"}
    for r, states in ((5, 5), (3, 2)):
        with pytest.raises(ConfigError, match="relative degree") as err:
            sj.plants.ControlAffine(
                chain_terms, name="c", states=[f"y{i}" for i in range(states)], params=Chain(),
                x0=[0.0] * states, relative_degree=r,
                dynamics=lambda t, x, u, p: x,
            )  # fmt: skip
        assert "\n" not in str(err.value)


class NoChain(sj.plants.AbstractPlant):
    """A plant of relative degree 3 whose state is not the normal form and which does not
    say how to read y'' from it."""

    name: str = "no_chain"
    state_names: tuple = ("y", "v", "i")
    relative_degree: int = 3
    input_sign: float = 1.0

    def default_params(self):
        return Chain()

    def default_x0(self):
        return (0.0, 0.0, 0.0)

    def dynamics(self, t, x, u, params, d=0.0):
        return jnp.stack([x[1], x[2], u + d])

    def output(self, x, params):
        return x[0]

    def output_rate(self, x, params):
        return x[1]

    def affine_terms(self, x, params):
        return 0.0 * x[0], 1.0 + 0.0 * x[0]

    def gain_floor(self, params):
        return jnp.asarray(0.0)


def test_a_plant_of_relative_degree_3_must_give_its_output_derivatives():
    with pytest.raises(ConfigError, match="give output_derivatives") as err:
        sj.register_plant(NoChain())
    assert "\n" not in str(err.value)


# --- the DC motor with current lag ----------------------------------------------------------
MOTOR = sj.plants.DCMotorLag()
MOTOR_PARAMS = MOTOR.default_params()


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    st.floats(-20.0, 20.0),
    st.floats(-50.0, 50.0),
)
def test_the_lagged_motor_obeys_its_physical_equations(display, u, d):
    """Integrated in its normal form (theta, omega, a), the motor's displayed state
    (theta, omega, i) moves as the motor does: theta' = omega, J omega' = K i - b omega -
    mgl sin(theta), L i' = u - R i - K omega + (J L / K) d, d being in theta^(3)."""
    p = MOTOR_PARAMS
    x = MOTOR.to_state(jnp.asarray(display), p)
    np.testing.assert_allclose(MOTOR.to_display(x, p), display, rtol=1e-13, atol=1e-13)
    rate = MOTOR.dynamics(0.0, x, u, p, d)
    _, along = jax.jvp(lambda z: MOTOR.to_display(z, p), (x,), (rate,))
    theta, omega, current = display
    expected = [
        omega,
        (p.K * current - p.b * omega - p.mgl * np.sin(theta)) / p.J,
        (u - p.R * current - p.K * omega) / p.L + (p.J / p.K) * d,
    ]
    np.testing.assert_allclose(np.asarray(along), expected, rtol=1e-10, atol=1e-9)
    assert MOTOR.output_derivatives(x, p) == (x[0], x[1], x[2])
    F, G = MOTOR.affine_terms(x, p)
    assert float(G) == pytest.approx(p.K / (p.J * p.L), rel=1e-15)
    np.testing.assert_allclose(float(rate[2]), float(F + G * u + d), rtol=1e-15, atol=1e-12)


def test_the_lagged_motor_prepares_its_ratios_once():
    """``prepare`` gives the ratios its methods use; they compute the same from the plain
    parameters (the bridge's and the identification's calls). A controller whose model has
    other parameters turns the measured current into its own a."""
    prepared = MOTOR.prepare(MOTOR_PARAMS)
    assert MOTOR.prepare(prepared) is prepared
    x = jnp.asarray([0.4, -1.2, 0.7])
    for method in (MOTOR.affine_terms, MOTOR.to_state, MOTOR.to_display):
        np.testing.assert_array_equal(
            jnp.stack(method(x, MOTOR_PARAMS)), jnp.stack(method(x, prepared))
        )
    np.testing.assert_array_equal(
        MOTOR.dynamics(0.0, x, 1.5, MOTOR_PARAMS, 2.0), MOTOR.dynamics(0.0, x, 1.5, prepared, 2.0)
    )
    model = MOTOR_PARAMS._replace(J=0.012, mgl=0.06)
    seen = MOTOR.observed_state(x, MOTOR_PARAMS, model)
    current = MOTOR.to_display(x, MOTOR_PARAMS)[2]
    np.testing.assert_array_equal(seen[:2], x[:2])
    expected = (model.K * current - model.b * x[1] - model.mgl * np.sin(x[0])) / model.J
    np.testing.assert_allclose(float(seen[2]), float(expected), rtol=1e-13)
    info = PLANTS["dc_motor_lag"]
    assert info.relative_degree == 3 and dict(info.derivatives) == {"omega": "theta"}
