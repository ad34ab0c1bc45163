"""Describing functions of the switching nonlinearities (NumPy; docs/derivations.md,
"Chattering prediction").

The describing function of a nonlinearity f driven by s = A sin(omega t) is its first
harmonic over the input, as a complex gain:

    N(A, omega) = (1 / (pi A)) int_0^(2 pi) f(A sin th, A omega cos th) (sin th + j cos th) dth

(the sin th part in phase with s, the cos th part in phase with s' = j omega s), the
definition python-control's ``describing_function`` evaluates for a static f. Every function
here takes arrays of A (and omega) and broadcasts. Where the integral has a closed form it is
used (sign, sat, |s|^alpha sign(s), the twisting pair); otherwise :func:`first_harmonic`
integrates numerically.
"""

import functools
import math

import numpy as np

from .._spec.errors import ConfigError

# Points of the numerical first harmonic over one period: a multiple of 4, so that the zero
# crossings of s and s' (th = 0, pi/2, pi, 3 pi/2), where a sign switches, fall on cell edges
# and the midpoint rule integrates each piece of a discontinuous f without a split cell.
POINTS = 1024


def first_harmonic(f, A, omega=1.0, points: int = POINTS):
    """N(A, omega) of ``f(s, ds)`` by the midpoint rule over one period (see the module).

    The midpoint rule is spectrally accurate for a smooth periodic integrand (tanh) and
    exact on each constant piece of a relay; a kink (sat) costs O(1/points^2).
    """
    A = np.asarray(A, dtype=float)[..., None]
    omega = np.asarray(omega, dtype=float)[..., None]
    th = (np.arange(points) + 0.5) * (2.0 * np.pi / points)
    values = f(A * np.sin(th), A * omega * np.cos(th))
    weight = np.sin(th) + 1j * np.cos(th)
    return np.sum(values * weight, axis=-1) * (2.0 / points) / A[..., 0]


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
    """tanh(s / phi): N = T(A / phi) / phi, T tabulated by :func:`first_harmonic`
    (:func:`_table`), real."""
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
# over [TABLE_LO, TABLE_HI], interpolated linearly in log-log (relative error about 1e-5);
# outside it the asymptotes, the linear regime below and the relay above, are exact.
TABLE_LO, TABLE_HI, TABLE_PER_DECADE = 1e-6, 1e8, 200


@functools.cache
def _table(kind: str, alpha: float):
    """(log x, log F(x)) of one dimensionless describing function (see :func:`_tabulated`)."""
    x = np.logspace(
        np.log10(TABLE_LO),
        np.log10(TABLE_HI),
        int(np.log10(TABLE_HI / TABLE_LO) * TABLE_PER_DECADE) + 1,
    )
    if kind.startswith("rate-"):
        sw = _SWITCH[kind[len("rate-") :]]
        # Q(y) with A = 1 and A omega / phi = y, phi = 1.
        values = first_harmonic(lambda s, ds: np.abs(s) ** alpha * sw(ds, 1.0), 1.0, x).imag
    else:
        sw = _SWITCH[kind]
        values = first_harmonic(lambda s, ds: np.abs(s) ** alpha * sw(s, 1.0), x).real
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
