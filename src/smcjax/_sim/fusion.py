"""Keeping a value XLA:CPU would otherwise recompute in each of its consumers."""

import jax
import jax.numpy as jnp


def computed_once(tree, finite):
    """``tree / 1``, with the 1 formed at run time from the finite value ``finite``: the
    same values bit for bit (x / 1 = x for every float, NaN and inf included).

    XLA:CPU's fusion copies a chain of cheap operations into every fusion that reads it,
    rather than keep its result, but never copies a divide. Where a term feeds several
    consumers and its chain is long (the conical tank's stage rate, the steps of its cube
    root), this keeps it. Where the chain is short, keeping it costs more than recomputing
    it, so it is applied per term, where measured (benchmarks/README.md, "Every example
    scenario").
    """
    one = jnp.asarray(finite, dtype=float) * 0.0 + 1.0
    return jax.tree.map(lambda a: a / one, tree)
