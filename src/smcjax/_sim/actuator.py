"""The actuator between the controller's command and the plant: deadband, rate limit and
first-order lag (``[actuator]``; docs/scenario.md).

The command u (already within the input bounds) passes a deadband, then a first-order lag
and a rate limit whose output a is what the plant receives:

    c = 0 for |u| <= delta, u - delta sign(u) otherwise      (deadband delta)
    a' = clip((c - a) / tau, -R, R)                          (lag tau, rate limit R)

With a rate limit and no lag, tau is the rollout's step dt: the output ramps at R while
the command is more than R dt away and then settles on it within a few steps, a fast
actuator whose speed is limited. The actuator's state a starts at 0 (the actuator at rest) and
evolves continuously in both modes: in sampled mode the held command drives it between the
samples, as a real actuator is driven.
"""

import equinox as eqx
import jax
import jax.numpy as jnp


class Actuator(eqx.Module):
    """Deadband, rate limit and first-order lag of the command (each optional).

    Parameters
    ----------
    lag : float, array or None
        Time constant tau [s] of the first-order lag. Data, not a static setting, so that a
        sweep can vmap over it (``smcjax.chattering_sweep``); a float is a compile-time
        constant of a jitted rollout all the same.
    rate_limit : float or None
        Largest |a'| R [input units / s].
    deadband : float
        Half-width delta of the deadband (0: none).
    step : float
        The rollout's step dt: the time constant of a rate limit without a lag.
    """

    lag: float | jax.Array | None = None
    rate_limit: float | None = eqx.field(static=True, default=None)
    deadband: float = eqx.field(static=True, default=0.0)
    step: float = eqx.field(static=True, default=1.0)

    @property
    def has_state(self) -> bool:
        return self.lag is not None or self.rate_limit is not None

    def init_state(self):
        """The lag's output a(0) = 0 (a scalar), or ``()`` for a static deadband."""
        return jnp.zeros(()) if self.has_state else ()

    def command(self, u):
        """The command after the deadband."""
        if self.deadband == 0.0:
            return u
        return jnp.where(jnp.abs(u) <= self.deadband, 0.0, u - self.deadband * jnp.sign(u))

    def rate(self, u, state):
        """a' for the command u (``()`` for a static actuator)."""
        if not self.has_state:
            return ()
        tau = self.step if self.lag is None else self.lag
        rate = (self.command(u) - state) / tau
        if self.rate_limit is not None:
            rate = jnp.clip(rate, -self.rate_limit, self.rate_limit)
        return rate

    def output(self, u, state):
        """What the plant receives for the command u."""
        return state if self.has_state else self.command(u)
