"""The search box of the tuners and the identification: :class:`Bounds`.

A box holds per-dimension limits ``lower < upper`` and, per dimension, whether it is searched
in ``log10`` coordinates. Two maps are defined on it:

Search coordinates
    ``c(x) = log10(x)`` on the log-scale dimensions and ``x`` on the others
    (:meth:`Bounds.to_search_space`, :meth:`Bounds.to_real_space`): where the swarm moves.
Unconstrained coordinates
    The logistic map ``x = c^-1(c(lo) + (c(hi) - c(lo)) sigmoid(z))`` from all of R^D onto the
    open box (:meth:`Bounds.from_unconstrained`) and its inverse
    (:meth:`Bounds.to_unconstrained`): where a gradient method (``smcjax.refine``) or a
    least-squares solver (``smcjax.identify``) moves, so that every iterate stays inside the
    box. A point on a bound has no finite z; :meth:`Bounds.to_unconstrained` moves it
    :data:`UNCONSTRAINED_EDGE` of the box (in search coordinates) inside, where the map's
    slope, and so the gradient reaching z, is small but not zero.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._spec.errors import ConfigError

#: How far inside the box, as a fraction of its width in search coordinates,
#: :meth:`Bounds.to_unconstrained` moves a point on (or within this of) a bound.
UNCONSTRAINED_EDGE = 1e-6


class Bounds(eqx.Module):
    """Per-dimension search box ``lower < upper``, optionally searched in log10 space.

    Parameters
    ----------
    lower, upper : array_like, shape (D,)
        Finite box limits in the real gain space, ``lower < upper`` in every dimension.
    log_scale : array_like of bool, shape (D,), optional
        Dimensions the swarm searches in ``log10`` coordinates (``lower > 0`` required there).
        Default: no dimension.

    Raises
    ------
    ConfigError
        If the shapes disagree, a limit is not finite, ``lower >= upper`` somewhere, or a
        log-scale dimension has ``lower <= 0``.

    Notes
    -----
    The limits are hyperparameters: build a ``Bounds`` from concrete values, outside ``jit``.
    They are array leaves (``eqx.filter_jit`` traces them, so a new box needs no new
    compilation) and are hashed by value, so optimisers holding them are hashable and
    ``jax.jit(opt.tell)`` works (the box then becomes a compile-time constant).
    """

    lower: jax.Array
    upper: jax.Array
    log_scale: jax.Array

    def __init__(self, lower: ArrayLike, upper: ArrayLike, log_scale: ArrayLike | None = None):
        lower_np = np.asarray(lower, dtype=np.float64)
        upper_np = np.asarray(upper, dtype=np.float64)
        if lower_np.ndim != 1 or lower_np.size == 0 or lower_np.shape != upper_np.shape:
            raise ConfigError(
                f"bounds: lower and upper must be non-empty 1-D arrays of one shape, "
                f"got {lower_np.shape} and {upper_np.shape}"
            )
        log_np = (
            np.zeros(lower_np.shape, dtype=bool)
            if log_scale is None
            else np.asarray(log_scale, dtype=bool)
        )
        if log_np.shape != lower_np.shape:
            raise ConfigError(
                f"bounds: log_scale must have shape {lower_np.shape}, got {log_np.shape}"
            )
        if not (np.all(np.isfinite(lower_np)) and np.all(np.isfinite(upper_np))):
            raise ConfigError("bounds: lower and upper must be finite")
        if np.any(lower_np >= upper_np):
            bad = np.flatnonzero(lower_np >= upper_np).tolist()
            raise ConfigError(f"bounds: lower < upper required, violated in dimensions {bad}")
        if np.any(log_np & (lower_np <= 0.0)):
            bad = np.flatnonzero(log_np & (lower_np <= 0.0)).tolist()
            raise ConfigError(f"bounds: log-scale dimensions need lower > 0, violated in {bad}")
        float_dtype = jnp.result_type(float)
        self.lower = jnp.asarray(lower_np, dtype=float_dtype)
        self.upper = jnp.asarray(upper_np, dtype=float_dtype)
        self.log_scale = jnp.asarray(log_np)

    def __hash__(self) -> int:
        limits = (self.lower, self.upper, self.log_scale)
        return hash(tuple(np.asarray(limit).tobytes() for limit in limits))

    @property
    def num_dims(self) -> int:
        """Number of dimensions ``D``."""
        return self.lower.shape[0]

    @property
    def search_lower(self) -> jax.Array:
        """Lower limits in search coordinates, shape (D,)."""
        return self.to_search_space(self.lower)

    @property
    def search_upper(self) -> jax.Array:
        """Upper limits in search coordinates, shape (D,)."""
        return self.to_search_space(self.upper)

    def to_search_space(self, x: ArrayLike) -> jax.Array:
        """Map real-space points (..., D) inside the box to search coordinates."""
        x = jnp.asarray(x)
        # The inner where keeps log10 away from non-positive values of linear dimensions.
        return jnp.where(self.log_scale, jnp.log10(jnp.where(self.log_scale, x, 1.0)), x)

    def to_real_space(self, z: ArrayLike) -> jax.Array:
        """Map search coordinates (..., D) inside the box to the real gain space.

        The result is clipped to ``[lower, upper]`` so that the rounding of ``10**z`` cannot
        put a point of a log-scale dimension outside the box.
        """
        z = jnp.asarray(z)
        return jnp.clip(jnp.where(self.log_scale, 10.0**z, z), self.lower, self.upper)

    def from_unconstrained(self, z: ArrayLike) -> jax.Array:
        """The point of the box at unconstrained coordinates z (..., D): the logistic map
        ``x = c^-1(c(lo) + (c(hi) - c(lo)) sigmoid(z))``, c the search coordinates.

        Every finite z lands in ``[lower, upper]``; a bound itself is reached only where
        ``sigmoid(z)`` rounds to 0 or 1 (|z| above about 37).
        """
        width = self.search_upper - self.search_lower
        return self.to_real_space(self.search_lower + width * jax.nn.sigmoid(z))

    def to_unconstrained(self, x: ArrayLike) -> jax.Array:
        """The unconstrained coordinates (..., D) of a point ``x`` of the box: the inverse
        of :meth:`from_unconstrained`.

        The edge rule: the point's fraction of the box in search coordinates is clipped to
        ``[UNCONSTRAINED_EDGE, 1 - UNCONSTRAINED_EDGE]`` first, so a point on a bound (which
        has no finite z) or nearer to it than that is moved 1e-6 of the box inside it.
        """
        width = self.search_upper - self.search_lower
        fraction = (self.to_search_space(x) - self.search_lower) / width
        edge = UNCONSTRAINED_EDGE
        return jax.scipy.special.logit(jnp.clip(fraction, edge, 1.0 - edge))
