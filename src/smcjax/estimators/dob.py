"""A model-based nonlinear disturbance observer (Chen, Ballance, Gawthrop and O'Reilly 2000,
"A nonlinear disturbance observer for robotic manipulators", IEEE Trans. Ind. Electron.).

For a plant y^(r) = F + G u + d whose state the sensor measures, the observer of the lumped
disturbance d (everything the model's F + G u lacks) is

    d^ = lambda (p + v),      p' = -lambda (p + v) - (F + G u),

with v = y^(r-1), the output chain's last state: then d^' = lambda (d - d^), a first-order
lag of bandwidth lambda on d, whatever the model's F + G u (docs/derivations.md,
"Disturbance observer"; p = w / lambda of the paper's w, so that its start, p(0) = -v(0)
for d^(0) = 0, does not depend on lambda, which the swarm may tune). It estimates no state:
every state is measured (``fills = "measured"``), and with ``compensate = true`` the law
cancels d^. Sampled, p is updated by the exact zero-order hold of its linear equation over
the sample, v and F + G u held: stable for every lambda T_s.
"""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .base import AbstractEstimator, Wiring


class DOB(AbstractEstimator):
    """The disturbance observer (``[estimator] kind = "dob"``, parameter ``bandwidth`` =
    lambda [1/s]). Its state is p; it starts at p = -v(0), so that d^(0) = 0."""

    name: ClassVar[str] = "dob"
    parameter_names: ClassVar[tuple[str, ...]] = ("bandwidth",)

    wiring: Wiring = eqx.field(static=True)
    bandwidth: float = eqx.field(static=True, default=20.0)

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("dob_p",)

    def _v(self, y):
        """v = y^(r-1): the reading of the output chain's last state."""
        return y[self.wiring.chain[-1]]

    def init_state(self, y0, x0):
        return -self._v(y0)

    def estimate(self, state, y, parameters):
        return jnp.stack([y[j] for j, _ in self.wiring.fill])

    def rate(self, state, y, u, known, parameters):
        return -parameters["bandwidth"] * (state + self._v(y)) - known

    def sample_update(self, state, y, u, known, parameters, sample_time):
        lam = parameters["bandwidth"]
        decay = jnp.exp(-lam * sample_time)
        return decay * state - (1.0 - decay) * (self._v(y) + known / lam)

    def disturbance(self, state, y, parameters):
        return parameters["bandwidth"] * (state + self._v(y))
