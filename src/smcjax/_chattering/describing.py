"""Describing functions of the switching nonlinearities (NumPy; docs/derivations.md,
"Chattering prediction").

The describing function of a nonlinearity f driven by s = A sin(omega t) is its first
harmonic over the input, as a complex gain:

    N(A, omega) = (1 / (pi A)) int_0^(2 pi) f(A sin th, A omega cos th) (sin th + j cos th) dth

(the sin th part in phase with s, the cos th part in phase with s' = j omega s), the
definition python-control's ``describing_function`` evaluates for a static f. Every function
here takes arrays of A (and omega) and broadcasts. Where the integral has a closed form it is
used (sign, sat, |s|^alpha sign(s), the twisting pair); the boundary-layer forms without one
are tabulated once per exponent in A / phi (:func:`_table`). :func:`first_harmonic`
integrates the definition for any f (the tests' reference).
"""

import functools
import math

import numpy as np

from .._spec.errors import ConfigError

# Gauss-Legendre nodes per quarter period of the numerical first harmonic. The quarters end
# at the zero crossings of s and s' (th = 0, pi/2, pi, 3 pi/2), where a relay switches, so
# the integrand is smooth on each (a relay's first harmonic is exact to rounding) but for a
# boundary layer's kinks.
NODES = 256


@functools.cache
def _quadrature(nodes: int):
    """(th, w): Gauss-Legendre nodes and weights on each quarter of [0, 2 pi]."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    quarter = np.pi / 4  # half the width of a quarter
    th = np.concatenate([quarter * (x + 1) + k * np.pi / 2 for k in range(4)])
    return th, np.tile(w * quarter, 4)


def first_harmonic(f, A, omega=1.0, nodes: int = NODES):
    """N(A, omega) of ``f(s, ds)`` by Gauss-Legendre quadrature over each quarter period
    (see the module): exact to rounding for a relay, spectrally accurate for a smooth f
    (tanh); a kink inside a quarter (sat) or |s|^alpha at s = 0 converges algebraically."""
    A = np.asarray(A, dtype=float)[..., None]
    omega = np.asarray(omega, dtype=float)[..., None]
    th, weights = _quadrature(nodes)
    values = f(A * np.sin(th), A * omega * np.cos(th))
    return np.sum(values * weights * (np.sin(th) + 1j * np.cos(th)), axis=-1) / (np.pi * A[..., 0])


def sign(A, phi=None):
    """sign(s): N = 4 / (pi A), real (the ideal relay)."""
    return 4.0 / (np.pi * np.asarray(A, dtype=float))


def sat(A, phi):
    """sat(s / phi): 1/phi inside the layer (A <= phi); for A > phi, with r = phi / A,
    N = (2 / (pi phi)) (asin r + r sqrt(1 - r^2)), real."""
    A = np.asarray(A, dtype=float)
    r = np.minimum(phi / A, 1.0)
    return (2.0 / (np.pi * phi)) * (np.arcsin(r) + r * np.sqrt(1.0 - r * r))


def tanh(A, phi):
    """tanh(s / phi): N = T(A / phi) / phi, T tabulated (:func:`_table`), real."""
    A = np.asarray(A, dtype=float)
    return _tabulated("tanh", 0.0, A / phi, 1.0, 4.0 * phi / (np.pi * A)) / phi


SWITCHING = {"sign": sign, "sat": sat, "tanh": tanh}


def switching(name: str, A, phi):
    """N(A) of the switching function ``name`` (``sign``, ``sat`` or ``tanh``) with boundary
    layer ``phi``."""
    try:
        return SWITCHING[name](A, phi)
    except KeyError:
        raise ConfigError(
            f"no describing function for switching {name!r}; valid: {', '.join(SWITCHING)}"
        ) from None


_SWITCH = {
    "sign": lambda s, phi: np.sign(s),
    "sat": lambda s, phi: np.clip(s / phi, -1.0, 1.0),
    "tanh": lambda s, phi: np.tanh(s / phi),
}


def _cos2_moment(alpha: float) -> float:
    """int_0^(pi/2) sin^alpha th cos^2 th dth = (sqrt(pi) / 4) Gamma(alpha/2 + 1/2) /
    Gamma(alpha/2 + 2)."""
    return 0.25 * math.sqrt(math.pi) * math.gamma(alpha / 2 + 0.5) / math.gamma(alpha / 2 + 2)


def _sin_moment(alpha: float) -> float:
    """int_0^(pi/2) sin^(alpha + 1) th dth = (sqrt(pi) / 2) Gamma(alpha/2 + 1) /
    Gamma(alpha/2 + 3/2)."""
    return 0.5 * math.sqrt(math.pi) * math.gamma(alpha / 2 + 1) / math.gamma(alpha / 2 + 1.5)


def power(A, alpha: float, name: str, phi):
    """|s|^alpha sw(s), the power-rate term: with sign,
    N = (4 / pi) A^(alpha - 1) int_0^(pi/2) sin^(alpha + 1) th dth (1.1128 A^(-1/2) for
    alpha = 1/2), real; with sat or tanh, N = phi^(alpha - 1) P(A / phi), P tabulated, which
    is the sign's N for A >> phi and that of |s|^alpha s / phi for A << phi."""
    if alpha == 0:
        return switching(name, A, phi)
    A = np.asarray(A, dtype=float)
    relay = (4.0 / np.pi) * _sin_moment(alpha) * A ** (alpha - 1.0)
    if name == "sign":
        return relay
    inside = (4.0 / np.pi) * _sin_moment(alpha + 1.0) * A**alpha / phi
    x = A / phi
    return _tabulated(
        name, alpha, x, inside * phi ** (1.0 - alpha), relay * phi ** (1.0 - alpha)
    ) * (phi ** (alpha - 1.0))


def power_of_rate(A, omega, alpha: float, name: str, phi):
    """|s|^alpha sw(s'), the twisting-type term of the second-order law (4.12), in phase with
    s' (its sin th part vanishes by symmetry): with sign,
    N = j (4 / pi) A^(alpha - 1) / (alpha + 1); with sat or tanh,
    N = j A^(alpha - 1) Q(A omega / phi), Q tabulated."""
    A = np.asarray(A, dtype=float)
    omega = np.asarray(omega, dtype=float)
    relay = (4.0 / np.pi) / (alpha + 1.0) + 0.0 * omega
    if name == "sign":
        return 1j * A ** (alpha - 1.0) * relay
    y = A * omega / phi
    # For A omega << phi, sw(s') = s'/phi: Q = (4 / pi) y int_0^(pi/2) sin^alpha cos^2.
    inside = (4.0 / np.pi) * y * _cos2_moment(alpha)
    return 1j * A ** (alpha - 1.0) * _tabulated(f"rate-{name}", alpha, y, inside, relay)


# The tables: TABLE_PER_DECADE points per decade of the dimensionless amplitude x (A / phi)
# over [TABLE_LO, TABLE_HI], and KINK_PER_DECADE over KINK, where the boundary layer's edge
# (x = 1) makes the describing function's curvature unbounded; interpolated linearly in
# log-log (relative error below 1e-6). Outside the table its asymptotes, the linear regime
# below and the relay above, are exact. Each entry is a quarter-period integral (the
# integrands are odd and half-wave symmetric) split where the layer's edge is crossed, with
# TABLE_NODES Gauss-Legendre nodes per piece: smooth pieces, integrated to about 1e-10.
TABLE_LO, TABLE_HI, TABLE_PER_DECADE = 1e-6, 1e8, 1000
KINK, KINK_PER_DECADE = (0.5, 2.0), 10_000
TABLE_NODES = 64


def _grid(lo, hi, per_decade):
    return np.logspace(np.log10(lo), np.log10(hi), int(np.log10(hi / lo) * per_decade) + 1)


# The power of the change of variable th = (pi/2) v^GRADING of the quarter-period integrals:
# it turns |sin th|^alpha at th = 0 into v^(GRADING (alpha + 1) - 1), smooth enough for
# Gauss-Legendre whatever alpha.
GRADING = 4


def _quarter_pieces(edge):
    """Nodes and weights (rows: one per ``edge``) for int_0^(pi/2) g(th) dth in two pieces,
    [0, edge] and [edge, pi/2], each by Gauss-Legendre in v with th = (pi/2) v^GRADING."""
    t, w = np.polynomial.legendre.leggauss(TABLE_NODES)
    cut = (np.asarray(edge)[:, None] / (np.pi / 2)) ** (1.0 / GRADING)
    v = np.concatenate([0.5 * cut * (t + 1), cut + 0.5 * (1 - cut) * (t + 1)], axis=1)
    dv = np.concatenate([0.5 * cut * w + 0 * t, 0.5 * (1 - cut) * w], axis=1)
    th = (np.pi / 2) * v**GRADING
    return th, dv * (np.pi / 2) * GRADING * v ** (GRADING - 1)


@functools.cache
def _table(kind: str, alpha: float):
    """(log x, log F(x)) of one dimensionless describing function (see :func:`_tabulated`):
    F(x) = (4 / (pi x)) int_0^(pi/2) |x sin th|^alpha sw(x sin th) sin th dth (phi = 1), or
    for ``rate-`` Q(y) = (4 / pi) int_0^(pi/2) sin^alpha th sw(y cos th) cos th dth."""
    x = np.union1d(_grid(TABLE_LO, TABLE_HI, TABLE_PER_DECADE), _grid(*KINK, KINK_PER_DECADE))
    with np.errstate(invalid="ignore"):
        if kind.startswith("rate-"):
            sw = _SWITCH[kind[len("rate-") :]]
            th, w = _quarter_pieces(np.arccos(np.minimum(1.0, 1.0 / x)))
            integrand = np.sin(th) ** alpha * sw(x[:, None] * np.cos(th), 1.0) * np.cos(th)
            values = (4.0 / np.pi) * np.sum(w * integrand, axis=1)
        else:
            sw = _SWITCH[kind]
            th, w = _quarter_pieces(np.arcsin(np.minimum(1.0, 1.0 / x)))
            s = x[:, None] * np.sin(th)
            integrand = np.abs(s) ** alpha * sw(s, 1.0) * np.sin(th)
            values = 4.0 / (np.pi * x) * np.sum(w * integrand, axis=1)
    return np.log(x), np.log(values)


def _tabulated(kind: str, alpha: float, x, below, above):
    """F(x) of ``kind`` ("sat", "tanh", "rate-sat", "rate-tanh") from its table; ``below``
    and ``above``: its asymptotes, used outside the table."""
    log_x, log_f = _table(kind, float(alpha))
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        inside = np.exp(np.interp(np.log(x), log_x, log_f))
    return np.where(x < TABLE_LO, below, np.where(x > TABLE_HI, above, inside))


def super_twisting(A, omega, k1, k2, name: str, phi):
    """The super-twisting pair k1 |s|^(1/2) sw(s) + k2 int sw(s) (the law's -s' with
    v = -k2 int sw(s)): N = k1 N_(1/2)(A) + k2 N_sw(A) / (j omega), complex."""
    return k1 * power(A, 0.5, name, phi) + k2 * switching(name, A, phi) / (
        1j * np.asarray(omega, dtype=float)
    )


def twisting(A, omega, r1, r2, name: str, phi):
    """The twisting pair r1 sw(s) + r2 sw(s') (the law's -s''): s' = A omega cos th has the
    amplitude A omega in phase with j s, so N = r1 N_sw(A) + j omega r2 N_sw(A omega); with
    sign, N = (4 / (pi A)) (r1 + j r2), whose phase atan(r2 / r1) does not depend on A."""
    omega = np.asarray(omega, dtype=float)
    return r1 * switching(name, A, phi) + 1j * omega * r2 * switching(
        name, np.asarray(A, dtype=float) * omega, phi
    )
