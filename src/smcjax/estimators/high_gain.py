"""A high-gain observer (Khalil) on a chain of r integrators, every pole at -omega/eps.

For a plant whose output y has relative degree r, y^(r) = phi(x, u), the observer of
y, y', ..., y^(r-1) is (docs/derivations.md, "Linear observers")

    z_i' = z_(i+1) + (alpha_(i+1) / eps^(i+1)) (y - z_0),   i = 0, ..., r - 2,
    z_(r-1)' = phi0 + (alpha_r / eps^r) (y - z_0),

with phi0 the controller's nominal model of y^(r) (0 when it has none) and the Hurwitz
polynomial s^r + alpha_1 s^(r-1) + ... + alpha_r = (s + omega)^r, alpha_i = C(r, i) omega^i:
every pole at -omega/eps. The sampled update is the exact zero-order hold of ``linear``.
"""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._spec.estimators import HighGainParams, check_relative_degree, high_gain_size
from .base import (
    AbstractEstimator,
    Wiring,
    filled_estimate,
    signal_initial_state,
    signal_state_names,
)
from .linear import Zoh, observer_rate, zoh, zoh_step


def high_gain_pole(params: HighGainParams):
    """p = omega/eps: every pole of the observer at -p."""
    return params.omega / params.eps


def high_gain_rate(z, y, params: HighGainParams, phi0=0.0):
    """z' of the high-gain observer; ``z`` has shape (r,), r the relative degree (1 to 5)."""
    r = high_gain_size(z)
    return observer_rate(z, y, phi0, high_gain_pole(params), r - 1)


def high_gain_zoh(params: HighGainParams, relative_degree: int, tau) -> Zoh:
    """The exact sampled form over ``tau`` (y and phi0 held): see :func:`linear.zoh`."""
    r = check_relative_degree(relative_degree)
    return zoh(r, high_gain_pole(params), tau, r - 1)


def high_gain_step(z, y, params: HighGainParams, tau, phi0=0.0):
    """z(k+1) from z(k), the sample y(k) and the model's phi0(k), both held over ``tau``."""
    return zoh_step(high_gain_zoh(params, high_gain_size(z), tau), z, y, phi0)


class HighGain(AbstractEstimator):
    """A high-gain observer on each measured signal, in the closed loop (``[estimator] kind =
    "high_gain"``): order + 1 states per signal (its value and ``order`` derivatives), every
    pole at -``omega`` (eps = 1).

    On the controlled output's chain, when it is the observer's whole state (order + 1 = r),
    the last row is driven by the model's y^(r) = F + G u at the estimate (Khalil's phi0);
    elsewhere phi0 = 0, a linear differentiator. Continuous mode integrates
    :func:`high_gain_rate`; sampled mode steps its exact zero-order hold
    (:func:`high_gain_step`), stable whatever omega T_s. It starts at the first reading, every
    derivative 0.
    """

    name: ClassVar[str] = "high_gain"
    parameter_names: ClassVar[tuple[str, ...]] = ("omega",)

    wiring: Wiring = eqx.field(static=True)
    order: int = eqx.field(static=True, default=1)
    omega: float = eqx.field(static=True, default=50.0)

    @property
    def state_names(self) -> tuple[str, ...]:
        return signal_state_names(self.wiring, self.order)

    def _phi0(self, j, known):
        w = self.wiring
        model = j == w.output and self.order + 1 == w.relative_degree
        return known if model else 0.0

    def init_state(self, y0, x0):
        return signal_initial_state(self.wiring, self.order, y0)

    def estimate(self, state, y, parameters):
        return filled_estimate(state, self.wiring)

    def rate(self, state, y, u, known, parameters):
        p = HighGainParams(eps=1.0, omega=parameters["omega"])
        return jnp.stack(
            [high_gain_rate(z, y[j], p, self._phi0(j, known)) for j, z in enumerate(state)]
        )

    def sample_update(self, state, y, u, known, parameters, sample_time):
        p = HighGainParams(eps=1.0, omega=parameters["omega"])
        return jnp.stack(
            [
                high_gain_step(z, y[j], p, sample_time, self._phi0(j, known))
                for j, z in enumerate(state)
            ]
        )
