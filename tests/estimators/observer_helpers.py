"""Helpers of the observer tests: one compiled scan of a sampled linear observer."""

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from smcjax.estimators import zoh_step


@jax.jit
def run_sampled(form, y, w, z0):
    """Row k: the observer's state at t_k, fed the samples y_j, w_j (j < k) held."""

    def sample(z, inputs):
        return zoh_step(form, z, inputs[0], inputs[1]), z

    return lax.scan(sample, z0, (y, w))[1]


def sampling_orders(make_form, signals, size, taus, n=10000, after=0.4):
    """The observed order in tau of each state's worst error after ``after`` s, over ``n``
    samples at each period: ``signals(t)`` gives (y, w, truths)."""
    errors = []
    for tau in taus:
        t = np.arange(n) * tau
        y, w, truths = signals(t)
        z = np.asarray(
            run_sampled(make_form(tau), jnp.asarray(y), jnp.asarray(w), jnp.zeros(size))
        )
        late = t > after
        errors.append([np.abs(z[late, i] - truths[i][late]).max() for i in range(size)])
    errors = np.array(errors)
    return np.polyfit(np.log(taus), np.log(errors), 1)[0], errors
