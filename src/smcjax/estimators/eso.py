"""The linear extended state observer (Gao 2003), bandwidth-parameterised.

For a plant y^(r) = f + b0 u, f the total disturbance (everything but the nominal input
gain b0), the r + 1 states z_0, ..., z_(r-1), z_r estimate y, ..., y^(r-1) and f
(docs/derivations.md, "Linear observers"):

    z_i' = z_(i+1) + beta_(i+1) (y - z_0),          i = 0, ..., r - 2,
    z_(r-1)' = z_r + b0 u + beta_r (y - z_0),
    z_r' = beta_(r+1) (y - z_0),

beta_i = C(r + 1, i) omega_o^i (Gao 2003, "Scaling and bandwidth-parameterization based
controller tuning", ACC: every pole at -omega_o). A law may cancel the estimate z_r of f
(:func:`eso_disturbance`). The sampled update is the exact zero-order hold of ``linear``.
"""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._spec.estimators import EsoParams, check_relative_degree, eso_size
from .base import AbstractEstimator, Wiring
from .linear import Zoh, observer_rate, zoh, zoh_step


def eso_rate(z, y, u, params: EsoParams):
    """z' of the ESO; ``z`` has shape (r + 1,), r the relative degree (1 to 5)."""
    r = eso_size(z)
    return observer_rate(z, y, params.b0 * u, params.omega_o, r - 1)


def eso_zoh(params: EsoParams, relative_degree: int, tau) -> Zoh:
    """The exact sampled form over ``tau`` (y and u held; b0 folded into ``gamma_w``)."""
    r = check_relative_degree(relative_degree)
    return zoh(r + 1, params.omega_o, tau, r - 1, params.b0)


def eso_step(z, y, u, params: EsoParams, tau):
    """z(k+1) from z(k), the sample y(k) and the input u(k), both held over ``tau``."""
    return zoh_step(eso_zoh(params, eso_size(z), tau), z, y, u)


def eso_disturbance(z):
    """The estimate of the total disturbance f: the last state."""
    return jnp.asarray(z)[-1]


class ESO(AbstractEstimator):
    """A linear extended state observer of the controlled output's chain, in the closed loop
    (``[estimator] kind = "eso"``).

    Its r + 1 states estimate y, y', ..., y^(r-1) and the lumped disturbance f on
    y^(r) = F + G u + f, the model's F + G u at the estimate being its known input (b0 = 1):
    f is whatever the model lacks, a leak or the disturbance d. The law reads the chain's
    estimates, the other states from the sensor; with ``compensate`` the closed loop cancels
    f (u - f^ / G). Continuous mode integrates :func:`eso_rate`; sampled mode steps its exact
    zero-order hold (:func:`eso_step`). It starts at y = the first reading, the rest 0.
    """

    name: ClassVar[str] = "eso"
    parameter_names: ClassVar[tuple[str, ...]] = ("omega_o",)

    wiring: Wiring = eqx.field(static=True)
    omega_o: float = eqx.field(static=True, default=40.0)

    @property
    def state_names(self) -> tuple[str, ...]:
        name = self.wiring.signals[self.wiring.output]
        r = self.wiring.relative_degree
        return (*(f"{name}_d{k}" for k in range(r)), "disturbance")

    def init_state(self, y0, x0):
        z = jnp.zeros((self.wiring.relative_degree + 1,))
        return z.at[0].set(y0[self.wiring.output])

    def estimate(self, state, y, parameters):
        w = self.wiring
        return jnp.stack([state[k] if j == w.output else y[j] for j, k in w.fill])

    def rate(self, state, y, u, known, parameters):
        params = EsoParams(omega_o=parameters["omega_o"])
        return eso_rate(state, y[self.wiring.output], known, params)

    def sample_update(self, state, y, u, known, parameters, sample_time):
        params = EsoParams(omega_o=parameters["omega_o"])
        return eso_step(state, y[self.wiring.output], known, params, sample_time)

    def disturbance(self, state, y, parameters):
        return eso_disturbance(state)
