"""Request and result of the exposure assessment (ISO 5349-1, Directive 2002/44/EC).

One request is a working day: one or more tasks, each with its daily duration and exactly one
vibration input measured on the handle: a three-axis acceleration ``time_history``, a
narrowband ``spectrum`` or ``third_octave`` band values, in sensor axes, optionally with the
sensor's Euler angles (Eq. (4)). Public fields carry their units; floats must be finite.

Bounds and the rules behind them (each violation is a validation error naming the field):

* ``duration_h`` in (0, 24] per task, and the tasks' sum <= 24 h.
* Time history: ``sampling_rate_hz`` > 2 x the upper edge of ``highest_band_hz`` (the band must
  lie below the Nyquist frequency; 1250 Hz band: edge 10^3.15 = 1412.5 Hz, fs > 2825 Hz); at
  most :data:`MAX_SAMPLES` samples per axis (10 kHz for 120 s); equal axis lengths; duration
  N/fs long enough for :data:`bands.MIN_LINES_PER_BAND` FFT lines in ``lowest_band_hz``
  (6.3 Hz band: 4 / 1.456 Hz = 2.75 s); band table from ``lowest_band_hz`` <= 6.3 Hz to
  ``highest_band_hz`` >= 1250 Hz (defaults: exactly those), so it always spans ISO 5349-1.
* Spectrum: strictly increasing frequencies in (0, 20 000] Hz, equal lengths, r.m.s. >= 0.
* One-third-octave: band centres that name IEC 61260-1 bands 0.1 Hz to 20 kHz (nominal label
  or exact midband frequency, within 1 %), strictly increasing, r.m.s. >= 0.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import (BaseModel, ConfigDict, Field, PlainSerializer, ValidationInfo,
                      ValidatorFunctionWrapHandler, WrapValidator, field_validator, model_validator)

from solver.exposure import bands
from solver.request import EulerAnglesDeg

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]

InputKind = Literal["time_history", "spectrum", "third_octave"]
INPUT_KINDS: tuple[InputKind, ...] = ("time_history", "spectrum", "third_octave")
"""The three forms a task's vibration may take; a task gives exactly one."""

MAX_SAMPLES = 1_200_000
"""Samples per axis and task: 10 kHz for 120 s (or 20 kHz for 60 s)."""
MAX_LINES = 200_000
"""Spectral lines per axis and task."""
MAX_TASKS = 50
MAX_SAMPLING_RATE_HZ = 200_000.0
MAX_SPECTRUM_HZ = 20_000.0
ACTION_VALUE_M_S2 = 2.5
"""Daily exposure action value A(8), hand-arm, Directive 2002/44/EC Art. 3(1)(b)."""
LIMIT_VALUE_M_S2 = 5.0
"""Daily exposure limit value A(8), hand-arm, Directive 2002/44/EC Art. 3(1)(a)."""


def _as_samples(value: Any, handler: ValidatorFunctionWrapHandler) -> NDArray[np.float64]:
    """Samples of one axis as a float64 array (n,).

    A 1-D float64 array (from the CSV reader or the fast JSON reader) that is finite and of
    allowed length is taken as it is: no Python float per sample. Anything else, and an array
    that fails those checks, goes through the ``list[FiniteFloat]`` validator, so every error
    is reported as before, at the offending index (``x_m_s2.17``) or bound.
    """
    if (isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype == np.float64
            and 2 <= value.size <= MAX_SAMPLES and bool(np.isfinite(value).all())):
        return value
    listed = value.tolist() if isinstance(value, np.ndarray) else value
    return np.array(handler(listed), dtype=float)


Samples = Annotated[list[FiniteFloat], Field(min_length=2, max_length=MAX_SAMPLES),
                    WrapValidator(_as_samples),
                    PlainSerializer(lambda a: a.tolist(), return_type=list[float])]
"""Acceleration samples of one axis, m/s^2: a JSON list of numbers, held as a float64 array."""


class _Strict(BaseModel):
    """Input models: unknown fields, NaN and infinity refused, and no type coercion (``true`` or
    ``"30"`` for a number is an error, not 1 or 30)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


def _same_length(values: Any, info: ValidationInfo, reference: str) -> Any:
    """Axis ``info.field_name`` must have as many values as ``reference`` (if that is valid)."""
    if reference in info.data and len(values) != len(info.data[reference]):
        raise ValueError(f"{info.field_name} has {len(values)} values, {reference} has "
                         f"{len(info.data[reference])}: all axes need the same length")
    return values


def _nominal_band(value: float, field: str) -> int:
    n = bands.band_number(value)
    if n is None:
        raise ValueError(f"{field} = {value:g} Hz is not an IEC 61260-1 one-third-octave band "
                         f"centre between {bands.nominal_hz(bands.BAND_MIN):g} Hz and "
                         f"{bands.nominal_hz(bands.BAND_MAX):g} Hz (nominal label or exact "
                         f"10^(n/10), within {100 * bands.NOMINAL_MATCH:g} %)")
    return n


class TimeHistory(_Strict):
    """Acceleration samples per axis, m/s^2, uniformly sampled, in sensor axes; each axis is
    held as a float64 array (n,) (:data:`Samples`), given as a JSON list or an array.

    Fields are declared in the order their cross-checks need: each validator sees the fields
    before it, so every error is reported at the field it concerns.
    """

    lowest_band_hz: float = Field(6.3, description="Centre of the lowest band of the band "
                                  "table; at most 6.3 Hz (the ISO 5349-1 range)")
    highest_band_hz: float = Field(1250.0, description="Centre of the highest band of the band "
                                   "table; at least 1250 Hz")
    sampling_rate_hz: float = Field(gt=0.0, le=MAX_SAMPLING_RATE_HZ)
    x_m_s2: Samples
    y_m_s2: Samples
    z_m_s2: Samples

    @field_validator("lowest_band_hz")
    @classmethod
    def _lowest(cls, value: float) -> float:
        if _nominal_band(value, "lowest_band_hz") > bands.ISO5349_BANDS[0]:
            raise ValueError(f"lowest_band_hz must be <= {bands.nominal_hz(bands.ISO5349_BANDS[0]):g} Hz"
                             " (the band table covers at least the ISO 5349-1 range)")
        return value

    @field_validator("highest_band_hz")
    @classmethod
    def _highest(cls, value: float) -> float:
        if _nominal_band(value, "highest_band_hz") < bands.ISO5349_BANDS[1]:
            raise ValueError(f"highest_band_hz must be >= {bands.nominal_hz(bands.ISO5349_BANDS[1]):g} Hz"
                             " (the band table covers at least the ISO 5349-1 range)")
        return value

    @field_validator("sampling_rate_hz")
    @classmethod
    def _nyquist(cls, fs: float, info: ValidationInfo) -> float:
        if "highest_band_hz" in info.data:
            top_edge = float(bands.band_edges_hz(bands.band_number(info.data["highest_band_hz"]))[1])
            if not fs > 2.0 * top_edge:
                raise ValueError(
                    f"sampling_rate_hz = {fs:g} Hz is too low for the {info.data['highest_band_hz']:g} Hz "
                    f"band: its upper edge {top_edge:.1f} Hz must lie below the Nyquist frequency, "
                    f"so sampling_rate_hz must exceed {2 * top_edge:.1f} Hz")
        return fs

    @field_validator("x_m_s2")
    @classmethod
    def _long_enough(cls, values: NDArray[np.float64], info: ValidationInfo) -> NDArray[np.float64]:
        if "sampling_rate_hz" in info.data and "lowest_band_hz" in info.data:
            duration_s = len(values) / info.data["sampling_rate_hz"]
            needed_s = (bands.MIN_LINES_PER_BAND
                        / bands.bandwidth_hz(bands.band_number(info.data["lowest_band_hz"])))
            if duration_s < needed_s:
                raise ValueError(
                    f"x_m_s2 holds {duration_s:.3g} s of samples; the {info.data['lowest_band_hz']:g} Hz "
                    f"band needs at least {needed_s:.3g} s ({bands.MIN_LINES_PER_BAND} FFT lines "
                    "1/T apart inside the band)")
        return values

    @field_validator("y_m_s2", "z_m_s2")
    @classmethod
    def _lengths(cls, values: NDArray[np.float64], info: ValidationInfo) -> NDArray[np.float64]:
        return _same_length(values, info, "x_m_s2")

    def band_range(self) -> tuple[int, int]:
        return bands.band_number(self.lowest_band_hz), bands.band_number(self.highest_band_hz)


class Spectrum(_Strict):
    """Narrowband spectrum: r.m.s. acceleration per line and axis, m/s^2, in sensor axes."""

    frequencies_hz: list[FiniteFloat] = Field(min_length=1, max_length=MAX_LINES)
    x_m_s2: list[NonNegative] = Field(max_length=MAX_LINES)
    y_m_s2: list[NonNegative] = Field(max_length=MAX_LINES)
    z_m_s2: list[NonNegative] = Field(max_length=MAX_LINES)

    @field_validator("frequencies_hz")
    @classmethod
    def _increasing(cls, f: list[float]) -> list[float]:
        if any(b <= a for a, b in zip(f, f[1:])) or f[0] <= 0.0 or f[-1] > MAX_SPECTRUM_HZ:
            raise ValueError(f"frequencies_hz must be strictly increasing, within "
                             f"(0, {MAX_SPECTRUM_HZ:g}] Hz")
        return f

    @field_validator("x_m_s2", "y_m_s2", "z_m_s2")
    @classmethod
    def _lengths(cls, values: list[float], info: ValidationInfo) -> list[float]:
        return _same_length(values, info, "frequencies_hz")


class ThirdOctave(_Strict):
    """One-third-octave band r.m.s. acceleration per axis, m/s^2, in sensor axes."""

    band_centres_hz: list[FiniteFloat] = Field(min_length=1,
                                               max_length=bands.BAND_MAX - bands.BAND_MIN + 1)
    x_m_s2: list[NonNegative]
    y_m_s2: list[NonNegative]
    z_m_s2: list[NonNegative]

    @field_validator("band_centres_hz")
    @classmethod
    def _bands(cls, centres: list[float]) -> list[float]:
        numbers = [_nominal_band(f, "band_centres_hz") for f in centres]
        if any(b <= a for a, b in zip(numbers, numbers[1:])):
            raise ValueError("band_centres_hz must be strictly increasing, each band once")
        return centres

    @field_validator("x_m_s2", "y_m_s2", "z_m_s2")
    @classmethod
    def _lengths(cls, values: list[float], info: ValidationInfo) -> list[float]:
        return _same_length(values, info, "band_centres_hz")

    def band_numbers(self) -> list[int]:
        return [bands.band_number(f) for f in self.band_centres_hz]


class Task(_Strict):
    """One task of the working day: its daily exposure time and the handle's vibration."""

    name: str = Field(min_length=1, max_length=100)
    duration_h: float = Field(gt=0.0, le=24.0, description="Daily exposure time of the task")
    time_history: TimeHistory | None = None
    spectrum: Spectrum | None = None
    third_octave: ThirdOctave | None = None
    sensor_euler_deg: EulerAnglesDeg | None = Field(
        None, description="Sensor orientation, Eq. (4); omitted: sensor axes are the handle's "
                          "basicentric axes")

    @model_validator(mode="after")
    def _one_input(self) -> "Task":
        given = [k for k in INPUT_KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of time_history, spectrum, third_octave "
                             f"(got {len(given)}: {', '.join(given) or 'none'})")
        return self

    def input_kind(self) -> InputKind:
        return next(k for k in INPUT_KINDS if getattr(self, k) is not None)


class ExposureRequest(_Strict):
    """A working day of hand-arm vibration exposure."""

    tasks: list[Task] = Field(min_length=1, max_length=MAX_TASKS)

    @field_validator("tasks")
    @classmethod
    def _day(cls, tasks: list[Task]) -> list[Task]:
        total = sum(t.duration_h for t in tasks)
        if total > 24.0:
            raise ValueError(f"the tasks' duration_h add up to {total:g} h, more than a day (24 h)")
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise ValueError("task names must be unique")
        return tasks


class _Doc(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class BandTable(_Doc):
    """The bands behind a task's figures, in handle (basicentric) axes, r.m.s. m/s^2."""

    nominal_hz: list[float]
    exact_centre_hz: list[float]
    wh_factor: list[float] = Field(description="|Wh| at the exact centre (ISO 8041-1 Annex B)")
    unweighted_x_m_s2: list[float]
    unweighted_y_m_s2: list[float]
    unweighted_z_m_s2: list[float]
    weighted_x_m_s2: list[float]
    weighted_y_m_s2: list[float]
    weighted_z_m_s2: list[float]


class TaskResult(_Doc):
    name: str
    duration_h: float
    input_kind: InputKind
    method: str = Field(description="How a_hw was obtained")
    a_hwx_m_s2: float = Field(description="Frequency-weighted r.m.s., x_h (ISO 5349-1 Eq. (A.1))")
    a_hwy_m_s2: float
    a_hwz_m_s2: float
    a_hv_m_s2: float = Field(description="Vibration total value, ISO 5349-1 Eq. (1)")
    a_hv_band_sum_m_s2: float = Field(description="a_hv from the band table's weighted values; "
                                      "equals a_hv for spectra and bands, a cross-check for time histories")
    wh_filter_max_error: float | None = Field(
        None, description="Time histories: largest relative error of the digital Wh filter "
                          "against |Wh(f)|, 1-1250 Hz, at this sampling rate")
    partial_a8_m_s2: float = Field(description="a_hv sqrt(T/8 h), ISO 5349-1 Eq. (3) term")
    time_to_action_value_h: float | None = Field(
        description="Daily time at a_hv to reach A(8) = 2.5 m/s^2: 8 h (2.5/a_hv)^2; null if a_hv = 0")
    time_to_limit_value_h: float | None = Field(
        description="Daily time at a_hv to reach A(8) = 5 m/s^2; null if a_hv = 0")
    sensor_rotated: bool = Field(description="Sensor axes turned into handle axes with Eq. (4)")
    bands: BandTable


class ExposureResult(_Doc):
    """Daily exposure A(8) and its parts; the figures are ISO 5349-1 quantities."""

    standard: str = ("ISO 5349-1:2001 quantities (Wh per ISO 8041-1:2017 Table 3); "
                     "action and limit values of Directive 2002/44/EC")
    tasks: list[TaskResult]
    total_duration_h: float
    a8_m_s2: float = Field(description="Daily exposure A(8) = sqrt(sum a_hv,i^2 T_i / 8 h), "
                                       "ISO 5349-1 Eq. (3)")
    action_value_m_s2: float = ACTION_VALUE_M_S2
    limit_value_m_s2: float = LIMIT_VALUE_M_S2
    assessment: Literal["below action value", "at or above action value", "above limit value"]
    vwf_years_to_10_percent: float | None = Field(
        description="ISO 5349-1 Annex C Eq. (C.1): D_y = 31.8 A(8)^-1.06 years of exposure to "
                    "10 % prevalence of vibration white finger; null if A(8) = 0")
    notes: list[str]


class PointWeighted(_Doc):
    a_wx_m_s2: float
    a_wy_m_s2: float
    a_wz_m_s2: float
    rss_m_s2: float = Field(description="sqrt(a_wx^2 + a_wy^2 + a_wz^2)")


class TransmittedVibration(_Doc):
    """Wh-weighted r.m.s. of the simulated response at body points (MODEL.md 4.2)."""

    label: Literal["model prediction, not an ISO 5349 quantity"] = (
        "model prediction, not an ISO 5349 quantity")
    weighting: str = "Wh (ISO 8041-1) applied at each response frequency line"
    points: dict[str, PointWeighted]
