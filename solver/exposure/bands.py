"""One-third-octave bands of IEC 61260-1 (base 10) and the band analysis of time histories.

Band number n has the exact midband frequency f_m = 10^(n/10) Hz (IEC 61260-1:2014 Eq. (2),
base-10 ratio G = 10^(3/10), bandwidth designator b = 3) and the band edges
f_m 10^(-1/20) and f_m 10^(+1/20) (Eqs. (4), (5)). The nominal labels (1, 1.25, 1.6, 2, 2.5,
3.15, 4, 5, 6.3, 8 times powers of ten, IEC 61260-1 Annex E) name the bands; computations use
the exact frequencies. ISO 5349-1 evaluates hand-arm vibration over bands 6.3 Hz (n = 8) to
1250 Hz (n = 31).

Band analysis of a time history is FFT band summation: the one-sided power spectrum of the
whole record (rectangular window, no averaging) is summed over the FFT lines inside each band,
so the analysis is an ideal band-pass filter bank with exact base-10 edges. Chosen over a
bank of sixth-order Butterworth band filters because (a) the band powers add up exactly to
the record's mean square (Parseval), so band tables and overall values agree to rounding,
(b) the FFT of three 600 000-sample axes costs 28 ms of CPU, a bank of 24 sixth-order
Butterworth band filters (sosfilt) 460 ms (measured at fs = 10 kHz, docs/exposure.md), and
(c) low bands need no decimation. The price:
lines are 1/T apart, so the record must be long enough to resolve its lowest band
(:data:`MIN_LINES_PER_BAND`), and a tone between lines leaks a little power into the
neighbouring band (rectangular window).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft

NOMINAL_MANTISSAS = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)
"""Nominal midband labels of one decade, n mod 10 = 0..9 (IEC 61260-1 Annex E)."""
BAND_MIN, BAND_MAX = -10, 43
"""Band numbers the models accept: 0.1 Hz to 20 kHz."""
ISO5349_BANDS = (8, 31)
"""First and last band of ISO 5349-1 (6.3 Hz and 1250 Hz nominal)."""
NOMINAL_MATCH = 0.01
"""A stated band centre names band n if it is within 1 % of its nominal or exact frequency."""
MIN_LINES_PER_BAND = 4
"""A record of duration T has lines 1/T apart; its lowest band must hold at least 4 of them."""


def exact_centre_hz(n: ArrayLike) -> NDArray[np.float64]:
    """Exact midband frequency 10^(n/10) Hz of band numbers ``n``."""
    return 10.0 ** (np.asarray(n, dtype=float) / 10.0)


def nominal_hz(n: int) -> float:
    """Nominal label of band ``n`` (e.g. 6.3 for n = 8, 1250 for n = 31)."""
    return float(f"{NOMINAL_MANTISSAS[n % 10] * 10.0 ** (n // 10):.6g}")


def band_edges_hz(n: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper band edges 10^((n -+ 1/2)/10) of band numbers ``n`` (f_m 10^(-+1/20)).

    Both come from one expression of the edge's index, so band n's upper edge is band n + 1's
    lower edge to the bit: a line on it falls in exactly one band (f_m * 10^(1/20) and
    f_m+1 / 10^(1/20) differ by a rounding step at most boundaries)."""
    n = np.asarray(n, dtype=float)
    return _edge_hz(n), _edge_hz(n + 1.0)


def _edge_hz(n: NDArray[np.float64]) -> NDArray[np.float64]:
    """The lower edge of band n, the upper edge of band n - 1."""
    return 10.0 ** ((2.0 * n - 1.0) / 20.0)


def bandwidth_hz(n: int) -> float:
    lower, upper = band_edges_hz(n)
    return float(upper - lower)


def band_number(centre_hz: float) -> int | None:
    """Band number named by a stated centre frequency, or None if it names no band.

    A centre names band n when it lies within :data:`NOMINAL_MATCH` of the nominal label or
    the exact midband frequency of n, for n in [BAND_MIN, BAND_MAX].
    """
    if not centre_hz > 0.0:
        return None
    n = round(10.0 * math.log10(centre_hz))
    if not BAND_MIN <= n <= BAND_MAX:
        return None
    targets = (nominal_hz(n), float(exact_centre_hz(n)))
    return n if any(abs(centre_hz / t - 1.0) <= NOMINAL_MATCH for t in targets) else None


def band_of_frequency(frequencies_hz: ArrayLike) -> NDArray[np.int64]:
    """Band number containing each frequency: lower edge <= f < upper edge."""
    f = np.asarray(frequencies_hz, dtype=float)
    return np.floor(10.0 * np.log10(f) + 0.5).astype(np.int64)


def one_sided_power(samples: NDArray[np.float64], sampling_rate_hz: float
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Line frequencies (n_lines,) and one-sided power per line (n_axes, n_lines), (m/s^2)^2.

    ``samples`` is (n_axes, n_samples). Normalised so that the powers sum to the mean square
    of each row (Parseval): p_k = c_k |X_k|^2 / N^2 with c_k = 1 at DC and, for even N, at the
    Nyquist line, 2 elsewhere.
    """
    n = samples.shape[-1]
    spectrum = fft.rfft(samples, axis=-1)
    power = (spectrum.real**2 + spectrum.imag**2) / float(n) ** 2
    power[..., 1:(n + 1) // 2] *= 2.0
    return fft.rfftfreq(n, d=1.0 / sampling_rate_hz), power


def band_sums(frequencies_hz: NDArray[np.float64], power: NDArray[np.float64],
              bands: NDArray[np.int64]) -> NDArray[np.float64]:
    """Sum of ``power`` (n_axes, n_lines) over the lines in each band: (n_axes, n_bands).

    ``frequencies_hz`` must be increasing. A cumulative sum read at the band edges' positions,
    O(n_lines + n_bands).
    """
    lower, upper = band_edges_hz(bands)
    cumulative = np.concatenate([np.zeros((power.shape[0], 1)), np.cumsum(power, axis=-1)], axis=-1)
    lo = np.searchsorted(frequencies_hz, lower, side="left")
    hi = np.searchsorted(frequencies_hz, upper, side="left")
    return cumulative[:, hi] - cumulative[:, lo]
