"""Exposure assessment: a_hw per axis, a_hv, A(8), action/limit times, Annex C years.

ISO 5349-1:2001 quantities:

* a_hw = sqrt(sum_i (W_hi a_hi)^2) per axis, Eq. (A.1) (bands or lines), or the r.m.s. of the
  Wh-filtered acceleration (time histories, :func:`weighting.wh_filter`);
* vibration total value a_hv = sqrt(a_hwx^2 + a_hwy^2 + a_hwz^2), Eq. (1);
* daily exposure A(8) = sqrt(sum_i a_hv,i^2 T_i / T0), T0 = 8 h, Eqs. (2), (3); partial
  exposure A_i(8) = a_hv,i sqrt(T_i / T0);
* Annex C (informative), Eq. (C.1): D_y = 31.8 [A(8)]^-1.06 years of exposure for 10 % of an
  exposed group to develop vibration white finger (Table C.1: A(8) = 7 m/s^2 -> 4 years).

Directive 2002/44/EC Art. 3(1): exposure limit value 5 m/s^2, action value 2.5 m/s^2 as A(8);
at a_hv a task reaches A(8) = V after T = T0 (V / a_hv)^2.

Sensor axes are turned into the handle's basicentric axes (x_h, y_h, z_h) with Eq. (4),
a_handle = R a_sensor, R = Rx(alpha) Ry(beta) Rz(gamma). A time history is rotated sample by
sample. Spectra and band values carry no phase, so their per-axis powers are turned with the
squared entries of R, which is exact for uncorrelated axes; a_hv is unchanged by any rotation
(the trace of the covariance is invariant), so A(8) never depends on that assumption.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from solver.excitation import euler_rotation
from solver.errors import InvalidModelError
from solver.exposure import bands, weighting
from solver.exposure.models import (
    ACTION_VALUE_M_S2, LIMIT_VALUE_M_S2, BandTable, ExposureRequest, ExposureResult,
    PointWeighted, Spectrum, Task, TaskResult, ThirdOctave, TimeHistory, TransmittedVibration)

REFERENCE_DURATION_H = 8.0
"""T0 of A(8), ISO 5349-1 Eq. (2)."""
ANNEX_C_COEFFICIENT_YEARS = 31.8
ANNEX_C_EXPONENT = -1.06
"""D_y = 31.8 A(8)^-1.06, ISO 5349-1:2001 Annex C Eq. (C.1)."""


def daily_exposure(a_hv_m_s2: ArrayLike, duration_h: ArrayLike) -> float:
    """A(8) = sqrt(sum a_hv,i^2 T_i / 8 h), ISO 5349-1 Eq. (3); arrays of equal shape."""
    a, t = np.asarray(a_hv_m_s2, dtype=float), np.asarray(duration_h, dtype=float)
    return float(np.sqrt(np.sum(a**2 * t) / REFERENCE_DURATION_H))


def time_to_reach_h(a_hv_m_s2: float, value_m_s2: float) -> float | None:
    """Daily exposure time at a_hv for A(8) to reach ``value_m_s2``; None if a_hv = 0."""
    return REFERENCE_DURATION_H * (value_m_s2 / a_hv_m_s2) ** 2 if a_hv_m_s2 > 0.0 else None


def vwf_years(a8_m_s2: float) -> float | None:
    """ISO 5349-1 Annex C Eq. (C.1) group-mean exposure years to 10 % VWF; None if A(8) = 0."""
    return ANNEX_C_COEFFICIENT_YEARS * a8_m_s2 ** ANNEX_C_EXPONENT if a8_m_s2 > 0.0 else None


def _axes(model: TimeHistory | Spectrum | ThirdOctave) -> NDArray[np.float64]:
    """(3, n) array of the x, y, z values: axis-major, so FFTs and filters run on contiguous
    rows. Time-history samples are already float64 arrays (``models.Samples``): a copy."""
    return np.stack([np.asarray(v, dtype=float) for v in (model.x_m_s2, model.y_m_s2, model.z_m_s2)])


def _band_table(n: NDArray[np.int64], unweighted_power: NDArray[np.float64],
                weighted_power: NDArray[np.float64]) -> BandTable:
    """Band table from band powers (3, n_bands), (m/s^2)^2."""
    u, w = np.sqrt(unweighted_power), np.sqrt(weighted_power)
    return BandTable(
        nominal_hz=[bands.nominal_hz(int(k)) for k in n],
        exact_centre_hz=bands.exact_centre_hz(n).tolist(),
        wh_factor=weighting.wh_magnitude(bands.exact_centre_hz(n)).tolist(),
        unweighted_x_m_s2=u[0].tolist(), unweighted_y_m_s2=u[1].tolist(),
        unweighted_z_m_s2=u[2].tolist(),
        weighted_x_m_s2=w[0].tolist(), weighted_y_m_s2=w[1].tolist(), weighted_z_m_s2=w[2].tolist())


def _time_history(th: TimeHistory, rotation: NDArray[np.float64] | None
                  ) -> tuple[NDArray[np.float64], BandTable, float, str]:
    """a_hw (3,) from the digital Wh filter, the FFT band table, the filter's error."""
    samples = _axes(th)
    if rotation is not None:
        samples = rotation @ samples
    fs = th.sampling_rate_hz
    weighted = weighting.wh_filter(samples, fs)
    a_hw = np.sqrt(np.einsum("an,an->a", weighted, weighted) / samples.shape[1])
    frequencies, power = bands.one_sided_power(samples, fs)
    first, last = th.band_range()
    keep = frequencies < float(bands.band_edges_hz(last)[1])
    frequencies, power = frequencies[keep], power[:, keep]
    n = np.arange(first, last + 1)
    wh2 = weighting.wh_squared(frequencies)
    table = _band_table(n, bands.band_sums(frequencies, power, n),
                        bands.band_sums(frequencies, power * wh2, n))
    error = weighting.wh_sos(fs)[1]
    return a_hw, table, error, "r.m.s. of the Wh-filtered time history (digital filter, sosfilt)"


def _spectrum(sp: Spectrum, rotation: NDArray[np.float64] | None
              ) -> tuple[NDArray[np.float64], BandTable, None, str]:
    """a_hw (3,) = sqrt(sum_k |Wh(f_k)|^2 a_k^2) over lines; lines summed into bands."""
    f = np.asarray(sp.frequencies_hz, dtype=float)
    power = _axes(sp) ** 2
    if rotation is not None:
        power = rotation**2 @ power
    weighted = power * weighting.wh_squared(f)
    line_bands = bands.band_of_frequency(f)
    n = np.arange(min(int(line_bands[0]), bands.ISO5349_BANDS[0]),
                  max(int(line_bands[-1]), bands.ISO5349_BANDS[1]) + 1)
    table = _band_table(n, bands.band_sums(f, power, n), bands.band_sums(f, weighted, n))
    return np.sqrt(weighted.sum(axis=1)), table, None, "Wh at each spectral line, ISO 5349-1 Eq. (A.1)"


def _third_octave(to: ThirdOctave, rotation: NDArray[np.float64] | None
                  ) -> tuple[NDArray[np.float64], BandTable, None, str]:
    """a_hw (3,) = sqrt(sum_i (W_hi a_hi)^2), ISO 5349-1 Eq. (A.1), W_hi at exact centres."""
    n = np.asarray(to.band_numbers(), dtype=np.int64)
    power = _axes(to) ** 2
    if rotation is not None:
        power = rotation**2 @ power
    weighted = power * weighting.wh_squared(bands.exact_centre_hz(n))
    return (np.sqrt(weighted.sum(axis=1)), _band_table(n, power, weighted), None,
            "Wh at each band's exact centre, ISO 5349-1 Eq. (A.1)")


_ANALYSES = {"time_history": _time_history, "spectrum": _spectrum, "third_octave": _third_octave}


def _task(task: Task) -> TaskResult:
    kind = task.input_kind()
    angles = task.sensor_euler_deg
    rotation = euler_rotation(angles.alpha, angles.beta, angles.gamma) if angles is not None else None
    a_hw, table, error, method = _ANALYSES[kind](getattr(task, kind), rotation)
    a_hv = float(np.sqrt(np.sum(a_hw**2)))
    band_sum = math.sqrt(sum(sum(v * v for v in getattr(table, f"weighted_{ax}_m_s2"))
                             for ax in "xyz"))
    return TaskResult(
        name=task.name, duration_h=task.duration_h, input_kind=kind, method=method,
        a_hwx_m_s2=float(a_hw[0]), a_hwy_m_s2=float(a_hw[1]), a_hwz_m_s2=float(a_hw[2]),
        a_hv_m_s2=a_hv, a_hv_band_sum_m_s2=band_sum, wh_filter_max_error=error,
        partial_a8_m_s2=a_hv * math.sqrt(task.duration_h / REFERENCE_DURATION_H),
        time_to_action_value_h=time_to_reach_h(a_hv, ACTION_VALUE_M_S2),
        time_to_limit_value_h=time_to_reach_h(a_hv, LIMIT_VALUE_M_S2),
        sensor_rotated=rotation is not None, bands=table)


def _assessment(a8: float) -> Literal["below action value", "at or above action value",
                                       "above limit value"]:
    if a8 > LIMIT_VALUE_M_S2:
        return "above limit value"
    return "at or above action value" if a8 >= ACTION_VALUE_M_S2 else "below action value"


def _notes(request: ExposureRequest) -> list[str]:
    notes = ["a_hw, a_hv, A(8) and partial A(8) are ISO 5349-1:2001 quantities; the action and "
             "limit values are those of Directive 2002/44/EC Art. 3(1).",
             "The years to 10 % vibration white finger follow ISO 5349-1 Annex C (informative), "
             "a group estimate, not an individual prognosis."]
    if any(t.sensor_euler_deg is not None and t.time_history is None for t in request.tasks):
        notes.append("Spectra and band values were turned into handle axes assuming uncorrelated "
                     "axes; per-axis values depend on that assumption, a_hv and A(8) do not.")
    return notes


def assess(request: ExposureRequest) -> ExposureResult:
    """Daily hand-arm vibration exposure of the request's tasks (module docstring)."""
    tasks = [_task(t) for t in request.tasks]
    a8 = daily_exposure([t.a_hv_m_s2 for t in tasks], [t.duration_h for t in tasks])
    return ExposureResult(
        tasks=tasks, total_duration_h=sum(t.duration_h for t in tasks), a8_m_s2=a8,
        assessment=_assessment(a8), vwf_years_to_10_percent=vwf_years(a8), notes=_notes(request))


def weighted_response(frequencies_hz: ArrayLike, response_m_s2: ArrayLike,
                      points: Sequence[str] | None = None, *,
                      magnitude: Literal["rms", "peak"] = "rms") -> TransmittedVibration:
    """Wh-weighted r.m.s. of simulated response spectra at body points (issue item 4).

    ``response_m_s2`` is (n_frequencies, n_points, 3): acceleration magnitudes per line along
    x, y, z at each point (r.m.s. per line, or peak amplitudes with ``magnitude="peak"``,
    divided by sqrt(2)). a_w per axis = sqrt(sum_k |Wh(f_k)|^2 |r_k|^2); rss over the axes.
    ``points`` names the points (default "0", "1", ...). Labelled as a model prediction: ISO 5349
    defines the weighting for the handle, not for vibration inside the arm.
    """
    f = np.asarray(frequencies_hz, dtype=float)
    r = np.abs(np.asarray(response_m_s2, dtype=float))
    if f.ndim != 1 or r.ndim != 3 or r.shape[0] != f.size or r.shape[2] != 3:
        raise InvalidModelError(f"response_m_s2 must be (n_frequencies={f.size}, n_points, 3), "
                                f"got {r.shape}", stage="exposure")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(r)) and np.all(f > 0.0)):
        raise InvalidModelError("frequencies must be positive and finite, responses finite",
                                stage="exposure")
    names = list(points) if points is not None else [str(i) for i in range(r.shape[1])]
    if len(names) != r.shape[1]:
        raise InvalidModelError(f"{len(names)} point names for {r.shape[1]} points", stage="exposure")
    rms = r / math.sqrt(2.0) if magnitude == "peak" else r
    a_w = np.sqrt(np.einsum("f,fpa->pa", weighting.wh_squared(f), rms**2))
    rss = np.sqrt(np.sum(a_w**2, axis=1))
    return TransmittedVibration(points={
        name: PointWeighted(a_wx_m_s2=float(a[0]), a_wy_m_s2=float(a[1]), a_wz_m_s2=float(a[2]),
                            rss_m_s2=float(s))
        for name, a, s in zip(names, a_w, rss)})
