"""``sj.differentiate``: the derivatives of a sampled signal (a rig's log, an identification
record) by Levant's sampled differentiator, one ``jax.lax.scan`` over the samples."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._spec.errors import ConfigError
from .._spec.estimators import check_order, check_positive
from .levant import levant_step

#: The methods :func:`differentiate` knows.
DIFFERENTIATION_METHODS = ("levant",)
_KEYWORDS = ("order", "L", "method")


@functools.partial(jax.jit, static_argnames="order")
def _levant_scan(y, dt, L, order):
    """Row k: the estimates at t_k from the samples before it (z(0) = (y_0, 0, ..., 0))."""
    z0 = jnp.zeros(order + 1, y.dtype).at[0].set(y[0])

    def sample(z, y_k):
        return levant_step(z, y_k, L, order, dt), z

    _, rows = lax.scan(sample, z0, y)
    return rows


def _traced(value) -> bool:
    return isinstance(value, jax.core.Tracer)


def _check_signal(y):
    if _traced(y):
        shape = y.shape
    else:
        try:
            y = np.asarray(y, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError("y must be a 1-D array of numbers") from None
        shape = y.shape
    if len(shape) != 1 or shape[0] < 2:
        raise ConfigError(f"y must be a 1-D array of at least 2 samples, got shape {shape}")
    if not _traced(y):
        bad = np.flatnonzero(~np.isfinite(y))
        if bad.size:
            raise ConfigError(
                f"y must be finite: sample {int(bad[0])} is {float(y[bad[0]])!r} "
                f"({bad.size} non-finite in all)"
            )
    return jnp.asarray(y, dtype=float)


def differentiate(y, dt, *, order=2, L, method="levant", **unknown):
    """Estimates of y, y', ..., y^(order) of a signal sampled every ``dt``.

    Runs Livne and Levant's sampled form of Levant's differentiator
    (:func:`smcjax.estimators.levant_step`, docs/derivations.md "Levant's differentiator")
    over the samples. It starts from z = (y_0, 0, ..., 0), so the derivatives' first rows are
    its transient, which ends in a finite time, shorter the larger L. Row k is the estimate
    at t_k = k dt from the samples before t_k (a one-step predictor: row 0 is the initial
    state). Without noise the accuracy of y^(i) after the transient is of order
    L dt^(order+1-i); with noise of amplitude eps it is of order
    L^(i/(order+1)) eps^((order+1-i)/(order+1)), and L is best chosen just above the bound on
    |y^(order+1)|.

    Compiled once per ``order`` and signal length; ``dt``, ``L`` and ``y`` may be traced
    (``jax.grad`` through it, ``jax.vmap`` over signals or L).

    Parameters
    ----------
    y : array, shape (N,)
        The samples, N >= 2, finite.
    dt : float
        The sampling period, > 0.
    order : int, optional
        The highest derivative estimated, 1 to 5; default 2.
    L : float
        A bound on |y^(order+1)|, > 0 (required).
    method : str, optional
        ``"levant"`` (the only one).

    Returns
    -------
    jax.Array, shape (N, order + 1)
        Column i: the estimate of y^(i).

    Raises
    ------
    ConfigError
        On a bad argument, with one line naming it and the valid choices.
    """
    if unknown:
        valid = ", ".join(_KEYWORDS)
        raise ConfigError(f"differentiate: unknown keyword {sorted(unknown)[0]!r}; valid: {valid}")
    if method not in DIFFERENTIATION_METHODS:
        valid = ", ".join(DIFFERENTIATION_METHODS)
        raise ConfigError(f"unknown differentiation method {method!r}; valid: {valid}")
    order = check_order(order)
    if not _traced(dt):
        dt = check_positive(_scalar(dt, "dt"), "dt")
    if not _traced(L):
        L = check_positive(_scalar(L, "L"), "L")
    y = _check_signal(y)
    return _levant_scan(y, dt, L, order)


def _scalar(value, what: str):
    """A Python float from a number or a 0-d array; anything else is left for the check."""
    if isinstance(value, bool):
        return value
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        return value
    if array.shape == () and array.dtype.kind in "iuf":
        return float(array)
    if array.shape != () and array.dtype.kind in "iuf":
        raise ConfigError(f"{what} must be a single number, got an array of shape {array.shape}")
    return value
