"""Implicit Euler of the set-valued sign: the switching term of a sampled law chosen so that
it brings s to zero at the next sample when it can (docs/derivations.md, "Implicit
discretisation"; Acary and Brogliato 2010)."""

import jax.numpy as jnp


def implicit_sign(predicted, bound):
    """The sigma in Sgn(s_next) with s_next = predicted - bound sigma, i.e.
    sat(predicted / bound) = predicted / max(|predicted|, bound).

    ``predicted`` is s at the next sample without the switching term, ``bound`` the sample
    time times the term's height (>= 0). Where |predicted| <= bound the term lands s on zero
    (sigma inside [-1, 1]); beyond, it is the sign. Sgn(0) = [-1, 1] is resolved to 0 where
    both vanish.
    """
    scale = jnp.maximum(jnp.abs(predicted), bound)
    positive = scale > 0.0
    return jnp.where(positive, predicted / jnp.where(positive, scale, 1.0), 0.0)
