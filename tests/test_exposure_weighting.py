"""Wh weighting (ISO 8041-1) and one-third-octave bands (IEC 61260-1) of solver.exposure.

Reference values: ISO 8041-1:2017 Annex B, Table B.6 (Wh design-goal factors at the exact
band centres 10^(n/10), four significant figures) and Table 1 (Wh = 0.2020 at 500 rad/s), as
transcribed in the public test data of jmrplens/phonometry (tests/reference_data/vibration.py)
and agreeing with the three-digit ISO 5349-1:2001 Table A.2 values quoted there. The standards'
own text was not available; the Wh parameters are from ISO 8041-1 Table 3 as reproduced in the
Larson Davis HVM200 reference manual (Table 3.1, "source: ISO 8041").
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from solver.errors import AccuracyError
from solver.exposure import bands, weighting

# ISO 8041-1:2017 Table B.6, Wh: band number n -> design-goal factor (4 significant figures).
ANNEX_B_WH = {
    -1: 0.01586, 0: 0.02514, 1: 0.03985, 2: 0.06314, 3: 0.09992, 4: 0.1576, 5: 0.2461,
    6: 0.3754, 7: 0.5450, 8: 0.7272, 9: 0.8731, 10: 0.9514, 11: 0.9576, 12: 0.8958,
    13: 0.7820, 14: 0.6471, 15: 0.5192, 16: 0.4111, 17: 0.3244, 18: 0.2560, 19: 0.2024,
    20: 0.1602, 21: 0.1270, 22: 0.1007, 23: 0.07988, 24: 0.06338, 25: 0.05026, 26: 0.03980,
    27: 0.03137, 28: 0.02447, 29: 0.01862, 30: 0.01346, 31: 0.008940, 32: 0.005359,
    33: 0.002950, 34: 0.001544, 35: 0.0007878, 36: 0.0003978,
}
# ISO 5349-1:2001 Table A.2 (three figures), nominal band -> Wh.
TABLE_A2 = {6.3: 0.727, 8.0: 0.873, 10.0: 0.951, 12.5: 0.958, 16.0: 0.896, 20.0: 0.782,
            25.0: 0.647, 31.5: 0.519, 40.0: 0.411, 100.0: 0.160, 250.0: 0.0634, 1000.0: 0.0135}
# IEC 61260-1 Annex E nominal midband frequencies of bands 8..31.
NOMINAL_6_3_TO_1250 = [6.3, 8, 10, 12.5, 16, 20, 25, 31.5, 40, 50, 63, 80, 100, 125, 160, 200,
                       250, 315, 400, 500, 630, 800, 1000, 1250]


def _half_unit_of_4th_digit(value: float) -> float:
    return 0.5 * 10.0 ** (math.floor(math.log10(value)) - 3)


@pytest.mark.parametrize("n", sorted(ANNEX_B_WH))
def test_wh_matches_annex_b_to_its_four_digits(n: int) -> None:
    printed = ANNEX_B_WH[n]
    computed = float(weighting.wh_magnitude(10.0 ** (n / 10.0)))
    assert abs(computed - printed) <= _half_unit_of_4th_digit(printed) * 1.0001


def test_wh_iso5349_band_range_within_half_percent() -> None:
    """The issue's acceptance bound: 6.3-1250 Hz bands within 0.5 %."""
    n = np.arange(8, 32)
    computed = weighting.wh_magnitude(bands.exact_centre_hz(n))
    printed = np.array([ANNEX_B_WH[k] for k in n])
    assert np.max(np.abs(computed / printed - 1.0)) < 5e-3


def test_wh_reference_frequency_table_1() -> None:
    assert float(weighting.wh_magnitude(500.0 / (2.0 * math.pi))) == pytest.approx(0.2020, abs=5e-5)


def test_wh_matches_iso5349_table_a2() -> None:
    for nominal, printed in TABLE_A2.items():
        n = bands.band_number(nominal)
        assert float(weighting.wh_magnitude(bands.exact_centre_hz(n))) == pytest.approx(
            printed, abs=_half_unit_of_4th_digit(printed) * 10.0001)


def test_wh_blocks_dc() -> None:
    assert float(weighting.wh_magnitude(0.0)) == 0.0


def test_nominal_labels_and_exact_edges() -> None:
    assert [bands.nominal_hz(n) for n in range(8, 32)] == NOMINAL_6_3_TO_1250
    lower, upper = bands.band_edges_hz(31)
    assert float(upper) == pytest.approx(10 ** 3.15)
    assert float(lower) == pytest.approx(10 ** 3.05)
    every = np.arange(bands.BAND_MIN, bands.BAND_MAX + 1)
    lowers, uppers = bands.band_edges_hz(every)
    np.testing.assert_array_equal(uppers[:-1], lowers[1:])          # adjacent bands share their edge
    np.testing.assert_allclose(np.sqrt(lowers * uppers), bands.exact_centre_hz(every), rtol=1e-15)


def test_a_line_on_a_band_edge_falls_in_exactly_one_band() -> None:
    """Bands run from the lower edge up to but not including the upper one; lines exactly on
    band 20's edges go to band 20 and band 21."""
    lower, upper = bands.band_edges_hz(20)
    sums = bands.band_sums(np.array([float(lower), 100.0, float(upper)]), np.array([[1.0, 2.0, 4.0]]),
                           np.arange(19, 22))
    np.testing.assert_array_equal(sums, [[0.0, 3.0, 4.0]])
    assert bands.band_number(6.3) == 8
    assert bands.band_number(6.3096) == 8
    assert bands.band_number(1250) == 31
    assert bands.band_number(7.0) is None
    assert bands.band_number(-1.0) is None


# --- the digital filter against |Wh(f)| ------------------------------------------------------


def _steady_rms(y: np.ndarray, f_hz: np.ndarray, fs: float) -> np.ndarray:
    """r.m.s. of steady sinusoids (rows of y) by least squares on sin and cos."""
    t = np.arange(y.shape[1]) / fs
    s, c = np.sin(2 * np.pi * f_hz[:, None] * t), np.cos(2 * np.pi * f_hz[:, None] * t)
    ss, cc, sc = np.sum(s * s, 1), np.sum(c * c, 1), np.sum(s * c, 1)
    ys, yc = np.sum(y * s, 1), np.sum(y * c, 1)
    det = ss * cc - sc**2
    a, b = (ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det
    return np.sqrt((a**2 + b**2) / 2.0)


def test_filter_sinusoids_at_band_centres_10khz() -> None:
    """Sinusoids of amplitude 3 m/s^2 at the band centres 8-1000 Hz, fs = 10 kHz: the filtered
    r.m.s. equals |Wh(f)| 3/sqrt(2) within 1e-5 (the design's accuracy at this rate; the issue's
    bound is 1 %)."""
    fs = 10_000.0
    f = bands.exact_centre_hz(np.arange(9, 31))
    t = np.arange(int(3 * fs)) / fs
    x = 3.0 * np.sin(2 * np.pi * f[:, None] * t)
    y = weighting.wh_filter(x, fs)[:, int(fs):]
    rms = _steady_rms(y, f, fs)
    expected = weighting.wh_magnitude(f) * 3.0 / math.sqrt(2.0)
    assert np.max(np.abs(rms / expected - 1.0)) < 1e-5


@pytest.mark.parametrize("fs", [2830.0, 3000.0, 4000.0, 5000.0, 12_800.0, 51_200.0])
def test_filter_error_bound_per_sampling_rate(fs: float) -> None:
    """The returned error bounds |H(f)|/|Wh(f)| - 1 on an independent grid 1-1250 Hz."""
    sos, error = weighting.wh_sos(fs)
    f = np.linspace(1.0, 1250.0, 2000)
    response = np.abs(signal.sosfreqz(sos, worN=f, fs=fs)[1])
    actual = np.max(np.abs(response / weighting.wh_magnitude(f) - 1.0))
    assert actual <= error * 1.05 + 1e-9
    assert error < (5e-3 if fs >= 4000.0 else weighting.FILTER_TOLERANCE)


def test_filter_below_minimum_rate_refused() -> None:
    with pytest.raises(AccuracyError, match="2825"):
        weighting.wh_sos(2000.0)


def test_filter_constant_offset_gives_no_output() -> None:
    """A sensor offset (9.81 m/s^2 of gravity) is blocked from the first sample on."""
    y = weighting.wh_filter(np.full((1, 20_000), 9.81), 10_000.0)
    assert np.max(np.abs(y)) < 1e-9


def test_filter_white_noise_matches_frequency_path() -> None:
    """White noise at fs = 10 kHz: r.m.s. after the digital filter against
    sqrt(sum_k |Wh(f_k)|^2 p_k) over all FFT lines (the frequency-domain path), within 1 %."""
    fs = 10_000.0
    x = np.random.default_rng(1).standard_normal((2, int(20 * fs)))
    y = weighting.wh_filter(x, fs)
    f, p = bands.one_sided_power(x, fs)
    freq_path = np.sqrt(np.sum(p * weighting.wh_magnitude(f) ** 2, axis=1))
    time_path = np.sqrt(np.mean(y**2, axis=1))
    assert np.max(np.abs(time_path / freq_path - 1.0)) < 1e-2


# --- Parseval between the time and the frequency path ----------------------------------------


@pytest.mark.parametrize("n", [12_345, 12_346])
def test_parseval_line_powers_sum_to_mean_square(n: int) -> None:
    """Odd and even record lengths: the line powers sum to the mean square (Parseval); for an
    even length the Nyquist line, like DC, is counted once."""
    x = np.random.default_rng(2).standard_normal((3, n)) + 0.3
    f, p = bands.one_sided_power(x, 4000.0)
    assert np.allclose(p.sum(axis=1), np.mean(x**2, axis=1), rtol=1e-12)


def test_parseval_band_table_holds_all_power_of_band_limited_noise() -> None:
    """Noise synthesised only inside 6.3-1250 Hz bands: band powers add up to the mean square."""
    fs, n = 5000.0, 50_000
    rng = np.random.default_rng(3)
    lines = np.fft.rfftfreq(n, 1.0 / fs)
    lower, upper = bands.band_edges_hz(8)[0], bands.band_edges_hz(31)[1]
    inside = (lines > lower * 1.001) & (lines < upper * 0.999)
    spectrum = (rng.standard_normal(lines.size) + 1j * rng.standard_normal(lines.size)) * inside
    x = np.fft.irfft(spectrum, n)[None, :]
    f, p = bands.one_sided_power(x, fs)
    table = bands.band_sums(f, p, np.arange(8, 32))
    assert table.sum() == pytest.approx(float(np.mean(x**2)), rel=1e-10)


def test_tone_lands_in_its_band() -> None:
    fs, n = 10_000.0, 100_000
    t = np.arange(n) / fs
    x = (2.0 * np.sin(2 * np.pi * 100.0 * t))[None, :]
    f, p = bands.one_sided_power(x, fs)
    table = bands.band_sums(f, p, np.arange(8, 32))[0]
    assert table[20 - 8] == pytest.approx(2.0, rel=1e-9)  # 100 Hz band: (2/sqrt 2)^2
    assert table.sum() == pytest.approx(2.0, rel=1e-9)


def test_squared_magnitude_in_real_arithmetic() -> None:
    f = np.geomspace(0.1, 20_000.0, 500)
    assert np.allclose(weighting.wh_squared(f), np.abs(weighting.wh_response(f)) ** 2, rtol=1e-12)
