"""Uncertainty of a least-squares fit: standard errors, correlations, undetermined parameters.

With r the N residuals and J = dr/dtheta in the physical parameters at the optimum, the
covariance is s^2 (J^T J)^-1 with s^2 = |r|^2 / (N - P), P the free unknowns (the Gauss-Newton
approximation of the Hessian and the residual variance; docs/identify.md, "Uncertainty").

J^T J is scaled to unit diagonal; an eigenvalue below :data:`SINGULAR_TOLERANCE` times the
largest is a direction the data do not determine, and every unknown with a weight above
:data:`UNDETERMINED_WEIGHT` in it is reported :data:`UNDETERMINED` (no standard error, no
correlation); the others come from the pseudo-inverse. This finds unknowns that enter only
through a combination (the tank's R and H through R/H). The scaling makes it blind to an
unknown that the output merely hardly depends on (its column is scaled up to unit size like any
other): the fit finds those by their profile (``smcjax._identify.fit``, "Insensitive
parameters") and passes them in as ``undetermined``.

An unknown held by the fit (on a bound, or at its start when it is insensitive) is not free: the
others' covariance is the one with it held. One held on a bound is reported :data:`AT_BOUND`,
or undetermined if it lies in a degenerate direction with it free.
"""

from typing import NamedTuple

import numpy as np

SINGULAR_TOLERANCE = 1e-10
UNDETERMINED_WEIGHT = 0.01
UNDETERMINED = "undetermined"
AT_BOUND = "at bound"


class Uncertainty(NamedTuple):
    """What :func:`covariance` found: ``stderr[name]`` (a float, :data:`UNDETERMINED` or
    :data:`AT_BOUND`), ``correlation[a][b]`` (a float, or None where either has no standard
    error) and the undetermined names, in the order given."""

    stderr: dict
    correlation: dict
    undetermined: tuple


def _pseudo_covariance(jacobian, columns):
    """``(C, degenerate)``: C = (J^T J)^+ on ``columns`` (zero elsewhere), by the scaled
    eigendecomposition, and the set of columns in a degenerate direction."""
    p = jacobian.shape[1]
    columns = np.asarray(columns, dtype=int)
    information = jacobian[:, columns].T @ jacobian[:, columns]
    scale = np.sqrt(np.diag(information))
    degenerate = set(columns[~(scale > 0)].tolist())
    live = np.flatnonzero(scale > 0)
    inverse = np.zeros((p, p))
    if live.size:
        scaled = information[np.ix_(live, live)] / np.outer(scale[live], scale[live])
        eigenvalues, vectors = np.linalg.eigh(scaled)
        null = eigenvalues < SINGULAR_TOLERANCE * eigenvalues.max()
        for direction in vectors[:, null].T:
            degenerate.update(columns[live[np.abs(direction) > UNDETERMINED_WEIGHT]].tolist())
        kept = ~null
        pinv = (vectors[:, kept] / eigenvalues[kept]) @ vectors[:, kept].T
        index = columns[live]
        inverse[np.ix_(index, index)] = pinv / np.outer(scale[live], scale[live])
    return inverse, degenerate


def covariance(jacobian, residuals, names, fixed=(), undetermined=()) -> Uncertainty:
    """Standard errors, correlations and the undetermined unknowns at the optimum.

    Parameters
    ----------
    jacobian : (N, P) array
        dr/dtheta at the optimum, in the physical unknowns.
    residuals : (N,) array
    names : sequence of str
        The P unknowns.
    fixed : collection of str
        Unknowns the fit held (on a bound, or at their start).
    undetermined : collection of str
        Unknowns known to be undetermined (held at their start as insensitive).
    """
    jacobian = np.asarray(jacobian, dtype=float)
    residuals = np.asarray(residuals, dtype=float)
    n, p = jacobian.shape
    fixed = {i for i, name in enumerate(names) if name in set(fixed) | set(undetermined)}
    free = [i for i in range(p) if i not in fixed]
    variance = float(residuals @ residuals) / max(n - len(free), 1)
    inverse, missing = _pseudo_covariance(jacobian, free)
    missing.update(i for i, name in enumerate(names) if name in set(undetermined))
    if fixed - missing:
        # One held on a bound is undetermined rather than held there by the data when it
        # lies in a degenerate direction with it free.
        _, degenerate = _pseudo_covariance(jacobian, range(p))
        missing.update(degenerate & fixed)
    cov = variance * inverse
    stderr, correlation = {}, {}
    for i, a in enumerate(names):
        if i in missing:
            stderr[a] = UNDETERMINED
        elif i in fixed:
            stderr[a] = AT_BOUND
        else:
            stderr[a] = float(np.sqrt(cov[i, i]))
        correlation[a] = {}
        for j, b in enumerate(names):
            if i in fixed or i in missing or j in fixed or j in missing:
                correlation[a][b] = None
            else:
                correlation[a][b] = float(cov[i, j] / np.sqrt(cov[i, i] * cov[j, j]))
    return Uncertainty(
        stderr=stderr,
        correlation=correlation,
        undetermined=tuple(names[i] for i in sorted(missing)),
    )
