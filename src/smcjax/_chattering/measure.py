"""The chattering a simulation shows: the dominant frequency and the first-harmonic
amplitudes of s and u in a steady window of the trace (NumPy; docs/derivations.md,
"Chattering prediction").

The window's s is detrended (its least-squares line removed: the slow motion of the sliding
variable, e.g. under a slowly varying disturbance) and Hann-windowed, so that the slow
components leak nothing into the chattering band (the Hann window's sidelobes fall as
1/k^3). The frequency is the highest peak of its spectrum above the window's lowest
MIN_CYCLES bins, refined by a parabola through the log-magnitudes of the peak and its
neighbours. Each signal's amplitude is that of its first harmonic: the root-mean-square of
its spectrum in the band [BAND[0], BAND[1]] x omega around the peak (which holds a cycle
whose frequency wanders a little over the window), times sqrt(2), the Hann window's power
divided out. That is the amplitude the describing function predicts (the harmonic balance
keeps the first harmonic only).
"""

from typing import NamedTuple

import numpy as np

# Peaks below this many cycles per window are the slow motion, not the chattering.
MIN_CYCLES = 3
# The first harmonic's band, as multiples of the peak frequency.
BAND = (0.5, 1.5)
# Fewer samples than this in the window give no estimate.
MIN_SAMPLES = 32


class Oscillation(NamedTuple):
    """The measured cycle: frequency [rad/s], the first-harmonic amplitudes of s and u
    (None each where the window shows no oscillation, with ``reason`` saying why)."""

    frequency: float | None
    amplitude_s: float | None
    amplitude_u: float | None
    reason: str | None = None


def _detrended(t, x):
    basis = np.stack([np.ones_like(t), t - t.mean()], axis=1)
    return x - basis @ np.linalg.lstsq(basis, x, rcond=None)[0]


def _spectrum(x):
    window = np.hanning(x.size)
    return np.fft.rfft(x * window), window


def peak_frequency(t, x) -> float | None:
    """The dominant angular frequency of ``x`` sampled at the uniform times ``t`` (None
    where no bin above the lowest MIN_CYCLES stands out)."""
    spectrum, _ = _spectrum(_detrended(t, x))
    magnitude = np.abs(spectrum)
    if magnitude.size < MIN_CYCLES + 2 or not np.any(magnitude[MIN_CYCLES:-1] > 0):
        return None
    k = MIN_CYCLES + int(np.argmax(magnitude[MIN_CYCLES:-1]))
    if magnitude[k - 1] > magnitude[k]:
        # The largest counted bin is the lowest one, on the slope of the slow motion below
        # it: nothing above the slow motion stands out.
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b, c = np.log(magnitude[k - 1 : k + 2])
        shift = 0.5 * (a - c) / (a - 2 * b + c)
    # The vertex of a parabola through a maximum and its neighbours lies within half a bin
    # (a flat top could move it further, a negative frequency included).
    shift = float(np.clip(shift, -0.5, 0.5)) if np.isfinite(shift) else 0.0
    dt = (t[-1] - t[0]) / (t.size - 1)
    return float(2.0 * np.pi * (k + shift) / (t.size * dt))


def band_amplitude(t, x, omega: float) -> float:
    """The first-harmonic amplitude of ``x`` at ``omega``: sqrt(2) x the RMS of its
    Hann-windowed spectrum in BAND x omega, the window's power divided out."""
    spectrum, window = _spectrum(_detrended(t, x))
    dt = (t[-1] - t[0]) / (t.size - 1)
    frequencies = 2.0 * np.pi * np.fft.rfftfreq(t.size, dt)
    inside = (frequencies >= BAND[0] * omega) & (frequencies <= BAND[1] * omega)
    # Parseval on the one-sided spectrum: sum x^2 w^2 = (2 / n) sum_k |X_k|^2 (k > 0).
    power = 2.0 * np.sum(np.abs(spectrum[inside]) ** 2) / t.size
    mean_square = power / np.sum(window**2)
    return float(np.sqrt(2.0 * mean_square))


def measure(t, s, u) -> Oscillation:
    """The dominant cycle of a steady window: its frequency from s, the first-harmonic
    amplitudes of s and u at it."""
    t, s, u = (np.asarray(v, dtype=float) for v in (t, s, u))
    if t.size < MIN_SAMPLES:
        return Oscillation(None, None, None, f"the window holds {t.size} samples")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(u))):
        return Oscillation(None, None, None, "the rollout diverged")
    flat = _detrended(t, s)
    if not np.any(np.abs(flat) > 1e-14 * max(np.max(np.abs(s)), 1e-300)):
        return Oscillation(None, None, None, "s does not oscillate in the window")
    omega = peak_frequency(t, s)
    if omega is None:
        return Oscillation(None, None, None, "no peak above the slow motion")
    return Oscillation(omega, band_amplitude(t, s, omega), band_amplitude(t, u, omega))
