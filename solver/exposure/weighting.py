"""Frequency weighting Wh of ISO 5349-1 as ISO 8041-1 defines it.

Wh(s) = Hh(s) Hl(s) Ht(s) (ISO 8041-1:2017 Formula (5); the upward step of Formula (4) is absent
for Wh) with

* band-limiting high-pass, Formula (1): Hh = 1 / (1 + w1/(Q1 s) + (w1/s)^2)
* band-limiting low-pass, Formula (2):  Hl = 1 / (1 + s/(Q2 w2) + (s/w2)^2)
* acceleration-velocity transition, Formula (3): Ht = K (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)

and the exact Table 3 parameters f1 = 10^0.8 Hz, f2 = 10^3.1 Hz, Q1 = Q2 = 1/sqrt(2),
f3 = f4 = 100/(2 pi) Hz, Q4 = 0.64, K = 1. ISO 5349-1:2001 Table A.1 prints the same parameters
rounded (6.310 Hz, 1258.9 Hz, 0.71, 15.915 Hz); ISO 8041-1 Table 3 NOTE 2 says the unrounded
values are the definition. The rounded set misses the ISO 8041-1 Annex B factors by up to 0.4 %,
the exact set meets all of them to their four printed digits (``tests/test_exposure_weighting``).

Two realisations:

* :func:`wh_response` evaluates Wh(j 2 pi f) for spectra (exact).
* :func:`wh_sos` is a digital filter for time histories, applied with ``scipy.signal.sosfilt``:
  the six analog poles mapped exactly (z = exp(s/fs)), the high-pass double zero at z = 1, and
  an eighth-degree numerator fitted by linear least squares to the complex response (see
  :func:`_design`). The bilinear transform, prewarped at f1 and f2, is 2.2 % low at 1 kHz
  and 5.1 % low at 1250 Hz at fs = 10 kHz (the transition falls as 1/f and the bilinear map
  stretches frequency by tan(pi f/fs)/(pi f/fs)); the matched design is within 1e-6 of |Wh|
  from 1 Hz to 1250 Hz at fs = 10 kHz, 3e-4 at 5 kHz, 2e-3 at 4 kHz, and 1-3.6 % at
  2.83-3.5 kHz where 1250 Hz is close to the Nyquist frequency (ISO 8041-1 Table 5 allows
  +26 %/-21 % there). The error for the rate at hand is returned with the filter and reported
  in the result.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from solver.errors import AccuracyError

F1_HZ = 10.0 ** 0.8
"""Band-limiting high-pass corner, ISO 8041-1 Table 3 (6.3096 Hz)."""
F2_HZ = 10.0 ** 3.1
"""Band-limiting low-pass corner, ISO 8041-1 Table 3 (1258.9 Hz)."""
Q1 = Q2 = 1.0 / math.sqrt(2.0)
"""Butterworth quality factors of the band-limiting filters, ISO 8041-1 Table 3."""
F3_HZ = F4_HZ = 100.0 / (2.0 * math.pi)
"""Acceleration-velocity transition corners, ISO 8041-1 Table 3 (15.915 Hz)."""
Q4 = 0.64
"""Quality factor of the acceleration-velocity transition, ISO 8041-1 Table 3."""
K_GAIN = 1.0
"""Gain K of Wh, ISO 8041-1 Table 3."""

FILTER_TOLERANCE = 0.05
"""Largest relative magnitude error of :func:`wh_sos` against :func:`wh_response` accepted over
1-1250 Hz (a guard; measured errors are in docs/exposure.md: < 1e-6 at fs = 10 kHz)."""
MIN_SAMPLING_RATE_HZ = 2.0 * 10.0 ** 3.15
"""Lowest sampling rate for Wh (2825 Hz): twice the upper edge of the 1250 Hz band."""
_NUMERATOR_DEGREE = 8
_FIT_LOW_HZ = 1.0
_FIT_TOP_HZ = 1600.0
_FIT_TOP_NYQUIST = 0.9
_FIT_POINTS = 600
"""The numerator fit runs over [1 Hz, min(1600 Hz, 0.9 fs/2)], 600 points log spaced."""


def _s(frequencies_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
    return 2j * np.pi * frequencies_hz


def _highpass(s: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Formula (1), written in s^2 / (s^2 + w1 s/Q1 + w1^2) so that s = 0 gives 0."""
    w1 = 2.0 * np.pi * F1_HZ
    return s**2 / (s**2 + w1 / Q1 * s + w1**2)


def _lowpass(s: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Formula (2)."""
    w2 = 2.0 * np.pi * F2_HZ
    return w2**2 / (s**2 + w2 / Q2 * s + w2**2)


def _transition(s: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Formula (3), acceleration-velocity transition."""
    w3, w4 = 2.0 * np.pi * F3_HZ, 2.0 * np.pi * F4_HZ
    return K_GAIN * (1.0 + s / w3) * w4**2 / (s**2 + w4 / Q4 * s + w4**2)


def wh_response(frequencies_hz: ArrayLike) -> NDArray[np.complex128]:
    """Complex Wh(j 2 pi f), Formula (5); same shape as ``frequencies_hz`` (Hz, >= 0)."""
    s = _s(np.asarray(frequencies_hz, dtype=float))
    return _highpass(s) * _lowpass(s) * _transition(s)


def wh_magnitude(frequencies_hz: ArrayLike) -> NDArray[np.float64]:
    """Weighting factor |Wh(f)|; same shape as ``frequencies_hz``."""
    return np.abs(wh_response(frequencies_hz))


def wh_squared(frequencies_hz: ArrayLike) -> NDArray[np.float64]:
    """|Wh(f)|^2 in real arithmetic (for the many lines of an FFT); same shape as the input.

    |Hh|^2 = w^4 / ((w1^2 - w^2)^2 + (w1 w / Q1)^2), |Hl|^2 = w2^4 / ((w2^2 - w^2)^2 +
    (w2 w / Q2)^2), |Ht|^2 = K^2 (1 + w^2/w3^2) w4^4 / ((w4^2 - w^2)^2 + (w4 w / Q4)^2).
    """
    w2_ = (2.0 * np.pi * np.asarray(frequencies_hz, dtype=float)) ** 2
    w1, w2, w3, w4 = (2.0 * np.pi * f for f in (F1_HZ, F2_HZ, F3_HZ, F4_HZ))
    high = w2_**2 / ((w1**2 - w2_) ** 2 + w1**2 * w2_ / Q1**2)
    low = w2**4 / ((w2**2 - w2_) ** 2 + w2**2 * w2_ / Q2**2)
    transition = K_GAIN**2 * (1.0 + w2_ / w3**2) * w4**4 / ((w4**2 - w2_) ** 2 + w4**2 * w2_ / Q4**2)
    return high * low * transition


def _poles(w0: float, q: float) -> NDArray[np.complex128]:
    """Roots of s^2 + (w0/q) s + w0^2 (rad/s)."""
    return np.roots([1.0, w0 / q, w0**2]).astype(complex)


def _fit_grid(fs: float) -> NDArray[np.float64]:
    return np.geomspace(_FIT_LOW_HZ, min(_FIT_TOP_HZ, _FIT_TOP_NYQUIST * fs / 2.0), _FIT_POINTS)


@lru_cache(maxsize=32)
def _design(sampling_rate_hz: float) -> tuple[NDArray[np.float64], float]:
    """SOS of the digital Wh and its largest relative magnitude error over 1-1250 Hz.

    Poles: z = exp(p/fs) of the six analog poles (Formulae (1)-(3)). Zeros: the double zero of
    the high-pass at z = 1 (DC blocked exactly) times N(d) = sum_k c_k d^k, d = 1 - z^-1, of
    degree :data:`_NUMERATOR_DEGREE`, fitted by linear least squares to the complex relative
    error, min sum |d^2 N(d_k) / (Wh_k A(z_k)) - 1|^2 on :func:`_fit_grid` (A fixed, so the
    problem is linear; the d^k basis, columns scaled to unit norm, stays well conditioned
    where f << fs). Everything is kept in factored form: a sixth-order polynomial with poles
    within 1e-3 of z = 1 would lose the response to rounding.
    """
    fs = sampling_rate_hz
    poles = np.exp(np.concatenate([
        _poles(2.0 * np.pi * F1_HZ, Q1), _poles(2.0 * np.pi * F2_HZ, Q2),
        _poles(2.0 * np.pi * F4_HZ, Q4)]) / fs)
    f = _fit_grid(fs)
    zinv = np.exp(-2j * np.pi * f / fs)
    d = 1.0 - zinv
    target = wh_response(f) * np.prod(1.0 - poles[None, :] * zinv[:, None], axis=1) / d**2
    basis = d[:, None] ** np.arange(_NUMERATOR_DEGREE + 1) / target[:, None]
    lhs = np.concatenate([basis.real, basis.imag])
    scale = np.linalg.norm(lhs, axis=0)
    rhs = np.concatenate([np.ones(f.size), np.zeros(f.size)])
    c = np.linalg.lstsq(lhs / scale, rhs, rcond=None)[0] / scale
    d_roots = np.roots(c[::-1])
    zeros = np.concatenate([[1.0, 1.0], 1.0 / (1.0 - d_roots)])
    gain = float(np.real(c[-1] * np.prod(1.0 - d_roots)))
    all_poles = np.concatenate([poles, np.zeros(zeros.size - poles.size)])
    sos = signal.zpk2sos(zeros, all_poles, gain)
    check = np.geomspace(1.0, 1250.0, 400)
    error = float(np.max(np.abs(np.abs(signal.sosfreqz(sos, worN=check, fs=fs)[1])
                                / wh_magnitude(check) - 1.0)))
    if error > FILTER_TOLERANCE:
        raise AccuracyError(
            f"Wh digital filter at fs = {fs:g} Hz deviates {100 * error:.2f} % from Wh(f) "
            f"between 1 and 1250 Hz (tolerance {100 * FILTER_TOLERANCE:.0f} %)",
            stage="exposure", sampling_rate_hz=fs)
    return sos, error


def wh_sos(sampling_rate_hz: float) -> tuple[NDArray[np.float64], float]:
    """Second-order sections (5, 6) of the digital Wh filter and its largest relative magnitude
    error against Wh(f) over 1-1250 Hz, for ``sampling_rate_hz`` >= MIN_SAMPLING_RATE_HZ.

    Raises AccuracyError if that error exceeds :data:`FILTER_TOLERANCE`.
    """
    if sampling_rate_hz < MIN_SAMPLING_RATE_HZ:
        raise AccuracyError(
            f"sampling rate {sampling_rate_hz:g} Hz is below {MIN_SAMPLING_RATE_HZ:.0f} Hz, twice "
            "the upper edge of the 1250 Hz band that Wh covers", stage="exposure")
    sos, error = _design(float(sampling_rate_hz))
    return sos.copy(), error


def wh_filter(samples_m_s2: NDArray[np.float64], sampling_rate_hz: float) -> NDArray[np.float64]:
    """Wh-weighted acceleration, same shape as ``samples_m_s2`` (..., n_samples), along the last
    axis.

    The filter starts in the steady state of a constant input equal to the record's mean, so a
    sensor offset (which the high-pass blocks) does not ring as a step at the start.
    """
    sos = wh_sos(sampling_rate_hz)[0]
    x = np.asarray(samples_m_s2, dtype=float)
    zi = signal.sosfilt_zi(sos)[:, None, :] * np.mean(x, axis=-1).reshape(1, -1, 1)
    zi = zi.reshape((sos.shape[0],) + x.shape[:-1] + (2,))
    return signal.sosfilt(sos, x, axis=-1, zi=zi)[0]
