"""The quality of a fit: are the residuals the sensor's noise, as the standard errors assume?

A least-squares fit always returns parameters, and its standard errors are small whenever the
log is long; they mean something only when the model can represent the run, so that what is
left over is the measurement noise: residuals the size of the noise and white. Three checks
(docs/identify.md, "Fit quality"), each with its threshold:

Size
    The RMSE over the noise level sigma. sigma is the user's (``noise``) or estimated from
    the residuals' high-frequency part: the second differences d_k = r_{k+1} - 2 r_k + r_{k-1}
    of white noise have variance 6 sigma^2, while a model error, smooth on the sample scale,
    hardly enters them; the estimate is the robust 1.4826 median|d| / sqrt(6) (the median
    ignores the few large d_k at input steps). A ratio above :data:`RMSE_NOISE_LIMIT` is
    poor: the residuals hold a model error at least sqrt(3) times the noise.
Whiteness
    The lag-1 autocorrelation rho_1 = sum r_k r_{k+1} / sum r_k^2 (about the origin, so an
    offset counts as correlation). For white residuals rho_1 is about normal with standard
    deviation 1/sqrt(N); above :data:`WHITENESS_Z` / sqrt(N) in size (a 0.3 % false alarm
    rate) the residuals are systematic, and the standard errors understate the error.
Bounds
    A parameter held on a bound of its box (the data want it beyond: the box decided it), or
    one whose optimum lies next to a bound, within ``BOUND_FRACTION`` of its box
    (``smcjax._identify.fit``), where the bound may have stopped the solver.

A fit is poor when any check fails. Residuals below :data:`EXACT_FIT` times the output's
largest magnitude are the replay's rounding (a model fitted to its own simulation): no check
applies to them.
"""

import dataclasses
import math

import numpy as np

RMSE_NOISE_LIMIT = 2.0
WHITENESS_Z = 3.0
EXACT_FIT = 1e-9
#: 1 / Phi^-1(3/4): the median absolute deviation of a normal variable over its sigma.
MAD_TO_SIGMA = 1.482602218505602


def noise_from_residuals(residuals) -> float:
    """The noise level sigma from the residuals' second differences (module docstring)."""
    r = np.asarray(residuals, dtype=float)
    if r.size < 3:
        return math.nan
    second = r[2:] - 2.0 * r[1:-1] + r[:-2]
    return float(MAD_TO_SIGMA * np.median(np.abs(second)) / math.sqrt(6.0))


def lag1_autocorrelation(residuals) -> float:
    """rho_1 = sum r_k r_{k+1} / sum r_k^2 (0 for residuals that are all zero)."""
    r = np.asarray(residuals, dtype=float)
    energy = float(r @ r)
    return float(r[1:] @ r[:-1]) / energy if energy > 0 else 0.0


@dataclasses.dataclass(frozen=True)
class FitQuality:
    """The checks of a fit (module docstring) and their thresholds.

    Attributes
    ----------
    rmse : float
        Root-mean-square residual.
    noise : float
        The noise level sigma the RMSE is compared with.
    noise_given : bool
        sigma is the caller's (``noise=``), not estimated from the residuals.
    rmse_over_noise : float
        ``rmse / noise`` (inf for sigma 0); poor above ``rmse_over_noise_limit``.
    lag1 : float
        The residuals' lag-1 autocorrelation; not white above ``lag1_limit`` in size.
    lag1_limit : float
        ``WHITENESS_Z / sqrt(N)``.
    at_bound : dict
        ``name -> ("lower" or "upper", bound)`` of the parameters held on a bound.
    near_bound : dict
        ``name -> ("lower" or "upper", bound)`` of the free parameters whose optimum lies next
        to a bound.
    exact : bool
        The residuals are at the rounding level (``EXACT_FIT``): nothing to check.
    problems : tuple of str
        One phrase per failed check; empty for a good fit.
    """

    rmse: float
    noise: float
    noise_given: bool
    rmse_over_noise: float
    rmse_over_noise_limit: float
    lag1: float
    lag1_limit: float
    at_bound: dict
    near_bound: dict
    exact: bool
    problems: tuple

    @property
    def poor(self) -> bool:
        return bool(self.problems)

    @property
    def white(self) -> bool:
        return self.exact or abs(self.lag1) <= self.lag1_limit

    @property
    def noise_like(self) -> bool:
        """The residuals pass the size and whiteness checks."""
        return self.white and (self.exact or self.rmse_over_noise <= self.rmse_over_noise_limit)

    def warning(self) -> str:
        """One line naming every failed check ('' for a good fit)."""
        if not self.problems:
            return ""
        meaning = []
        if not self.noise_like:
            meaning.append("the standard errors assume white noise and understate the error")
        if self.at_bound or self.near_bound:
            meaning.append("a value on its bound is the box's, not the data's")
        return f"poor fit: {'; '.join(self.problems)} ({'; '.join(meaning)})"

    def to_json(self) -> dict:
        return {
            "poor": self.poor,
            "problems": list(self.problems),
            "rmse": self.rmse,
            "noise": self.noise,
            "noise_given": self.noise_given,
            "rmse_over_noise": self.rmse_over_noise,
            "rmse_over_noise_limit": self.rmse_over_noise_limit,
            "lag1_autocorrelation": self.lag1,
            "lag1_limit": self.lag1_limit,
            "white": self.white,
            "at_bound": {name: list(where) for name, where in self.at_bound.items()},
            "near_bound": {name: list(where) for name, where in self.near_bound.items()},
            "exact": self.exact,
        }


def assess_fit(
    residuals, y, at_bound: dict, near_bound: dict, noise: float | None = None
) -> FitQuality:
    """The checks of the residuals ``residuals`` of a fit to the output ``y``.

    ``at_bound`` and ``near_bound`` map each parameter held on a bound, or next to one, to
    ``(side, bound)``; ``noise`` is the caller's sigma (None: estimated from the residuals).
    """
    r = np.asarray(residuals, dtype=float)
    rmse = float(np.sqrt(np.mean(r**2)))
    sigma = noise_from_residuals(r) if noise is None else float(noise)
    ratio = rmse / sigma if sigma > 0 else (math.inf if rmse > 0 else 1.0)
    lag1 = lag1_autocorrelation(r)
    limit = WHITENESS_Z / math.sqrt(r.size)
    exact = rmse <= EXACT_FIT * float(np.max(np.abs(y)))
    problems = []
    if not exact and ratio > RMSE_NOISE_LIMIT:
        how = "given" if noise is not None else "estimated from the residuals"
        problems.append(
            f"rmse {rmse:.3g} is {ratio:.3g} times the noise {sigma:.3g} ({how}; limit "
            f"{RMSE_NOISE_LIMIT:g})"
        )
    if not exact and abs(lag1) > limit:
        problems.append(
            f"residuals not white (lag-1 autocorrelation {lag1:.3f}, limit {limit:.3f})"
        )
    for name, (side, bound) in at_bound.items():
        problems.append(f"{name} held on its {side} bound {bound:g}")
    for name, (side, bound) in near_bound.items():
        problems.append(f"{name} ends next to its {side} bound {bound:g}")
    return FitQuality(
        rmse=rmse,
        noise=sigma,
        noise_given=noise is not None,
        rmse_over_noise=ratio,
        rmse_over_noise_limit=RMSE_NOISE_LIMIT,
        lag1=lag1,
        lag1_limit=limit,
        at_bound=dict(at_bound),
        near_bound=dict(near_bound),
        exact=exact,
        problems=tuple(problems),
    )
