"""A(8), a_hv, action/limit times, Annex C years and sensor rotation (solver.exposure).

Worked examples: ISO 5349-2:2001 Annex E, as transcribed with their inputs and printed results
in the public tests of jmrplens/phonometry (tests/vibration/test_human_vibration.py): E.2.1
(a_hv 7.4 m/s^2 for 2.5 h -> A(8) = 4.1), E.2.4 (14.6 m/s^2 for 4000 s -> 5.4) and E.3
(forestry: 4.6 m/s^2 2 h, 6.0 m/s^2 1 h, 3.6 m/s^2 2 h -> partial 2.3, 2.1, 1.8, A(8) = 3.6);
the standard's own text was not available. Printed to two significant figures, so checked to
half a unit of the last printed digit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from solver.errors import InvalidModelError
from solver.exposure import ExposureRequest, assess, weighted_response
from solver.exposure.assessment import daily_exposure, time_to_reach_h, vwf_years
from solver.exposure.weighting import wh_magnitude
from solver.request import EulerAnglesDeg

LINE_HZ = 100.0
WH_100 = 0.1602  # ISO 8041-1 Table B.6 at 10^2 Hz


def _line_task(name: str, a_hv: float, hours: float, split=(1.0, 0.0, 0.0)) -> dict:
    """A task whose a_hv is known: one spectral line at 100 Hz with r.m.s. a/|Wh(100 Hz)|,
    shared over the axes in proportions ``split`` of the power."""
    amplitude = a_hv / float(wh_magnitude(LINE_HZ))
    x, y, z = (amplitude * math.sqrt(s) for s in split)
    return {"name": name, "duration_h": hours,
            "spectrum": {"frequencies_hz": [LINE_HZ], "x_m_s2": [x], "y_m_s2": [y], "z_m_s2": [z]}}


def _day(*tasks: dict) -> ExposureRequest:
    return ExposureRequest.model_validate({"tasks": list(tasks)})


def test_annex_e_2_1_single_tool() -> None:
    result = assess(_day(_line_task("tool", 7.4, 2.5)))
    assert abs(result.a8_m_s2 - 4.1) <= 0.05
    assert result.tasks[0].partial_a8_m_s2 == pytest.approx(result.a8_m_s2)


def test_annex_e_2_4_burst_tool() -> None:
    result = assess(_day(_line_task("nut runner", 14.6, 4000.0 / 3600.0)))
    assert abs(result.a8_m_s2 - 5.4) <= 0.05
    assert result.assessment == "above limit value"


def test_annex_e_3_forestry_day() -> None:
    result = assess(_day(_line_task("brush saw", 4.6, 2.0, (0.2, 0.3, 0.5)),
                         _line_task("felling", 6.0, 1.0, (0.5, 0.5, 0.0)),
                         _line_task("stripping", 3.6, 2.0)))
    partials = [t.partial_a8_m_s2 for t in result.tasks]
    assert np.all(np.abs(np.array(partials) - [2.3, 2.1, 1.8]) <= 0.05)
    assert abs(result.a8_m_s2 - 3.6) <= 0.05
    assert result.assessment == "at or above action value"
    assert result.total_duration_h == pytest.approx(5.0)
    assert result.tasks[0].a_hv_m_s2 == pytest.approx(4.6, rel=1e-12)


def test_daily_exposure_closed_form() -> None:
    assert daily_exposure([4.0], [8.0]) == pytest.approx(4.0)
    assert daily_exposure([2.0, 4.0], [4.0, 2.0]) == pytest.approx(math.sqrt((16 + 32) / 8))


def test_total_value_of_three_axes() -> None:
    """a_hv = sqrt(x^2 + y^2 + z^2), ISO 5349-1 Eq. (1): 3, 4, 12 -> 13."""
    request = ExposureRequest.model_validate({"tasks": [{
        "name": "t", "duration_h": 1.0,
        "third_octave": {"band_centres_hz": [16], "x_m_s2": [3 / 0.8958], "y_m_s2": [4 / 0.8958],
                         "z_m_s2": [12 / 0.8958]}}]})
    task = assess(request).tasks[0]
    assert task.a_hv_m_s2 == pytest.approx(13.0, rel=1e-4)  # 0.8958: 4 printed digits
    assert [task.a_hwx_m_s2, task.a_hwy_m_s2, task.a_hwz_m_s2] == pytest.approx([3, 4, 12], rel=1e-4)


def test_third_octave_sum_uses_annex_b_factors() -> None:
    """Eq. (A.1) over two bands with the published factors (16 Hz: 0.8958, 125 Hz: 0.1270)."""
    request = ExposureRequest.model_validate({"tasks": [{
        "name": "t", "duration_h": 1.0,
        "third_octave": {"band_centres_hz": [16, 125], "x_m_s2": [2.0, 10.0],
                         "y_m_s2": [0, 0], "z_m_s2": [0, 0]}}]})
    task = assess(request).tasks[0]
    assert task.a_hwx_m_s2 == pytest.approx(math.hypot(2 * 0.8958, 10 * 0.1270), rel=2e-4)
    assert task.bands.nominal_hz == [16.0, 125.0]
    assert task.bands.weighted_x_m_s2 == pytest.approx([2 * 0.8958, 10 * 0.1270], rel=5e-4)


def test_action_and_limit_times() -> None:
    assert time_to_reach_h(5.0, 2.5) == pytest.approx(2.0)
    assert time_to_reach_h(5.0, 5.0) == pytest.approx(8.0)
    assert time_to_reach_h(0.0, 2.5) is None
    task = assess(_day(_line_task("t", 10.0, 1.0))).tasks[0]
    assert task.time_to_action_value_h == pytest.approx(0.5)
    assert task.time_to_limit_value_h == pytest.approx(2.0)


def test_annex_c_years() -> None:
    """ISO 5349-1 Annex C: D_y = 31.8 A(8)^-1.06; Table C.1 pairs (A(8) 7 -> 4 years,
    3.7 -> 8, 14 -> 2, as quoted in the phonometry tests) to the table's whole years."""
    assert vwf_years(1.0) == pytest.approx(31.8)
    for a8, years in ((7.0, 4), (3.7, 8), (14.0, 2)):
        assert round(vwf_years(a8)) == years
    assert vwf_years(0.0) is None
    result = assess(_day(_line_task("t", 7.0, 8.0)))
    assert result.vwf_years_to_10_percent == pytest.approx(31.8 * 7.0 ** -1.06)


def test_assessment_bands() -> None:
    assert assess(_day(_line_task("t", 2.4, 8.0))).assessment == "below action value"
    assert assess(_day(_line_task("t", 2.5, 8.0))).assessment == "at or above action value"
    assert assess(_day(_line_task("t", 5.1, 8.0))).assessment == "above limit value"


@pytest.mark.parametrize("x_m_s2, a8", [(2.790785328420865, 2.5), (5.58157065684173, 5.0)])
def test_a8_exactly_on_a_threshold_is_at_the_action_value_not_above_the_limit(x_m_s2: float, a8: float) -> None:
    """Directive 2002/44/EC Art. 3(1) and 5: A(8) = 2.5 m/s^2 reaches the action value, A(8) =
    5 m/s^2 does not exceed the limit value (workers may not be exposed *above* it). The 16 Hz
    band values (8 h) were chosen so that A(8) comes out exactly on the threshold (asserted)."""
    result = assess(ExposureRequest.model_validate({"tasks": [{"name": "t", "duration_h": 8.0, "third_octave": {
        "band_centres_hz": [16], "x_m_s2": [x_m_s2], "y_m_s2": [0], "z_m_s2": [0]}}]}))
    assert result.a8_m_s2 == a8
    assert result.assessment == "at or above action value"


def test_labels_say_iso_5349() -> None:
    result = assess(_day(_line_task("t", 3.0, 1.0)))
    assert "ISO 5349-1" in result.standard
    assert any("ISO 5349-1" in n for n in result.notes)


# --- time histories ---------------------------------------------------------------------------


def _sine_history(f_hz: float, amplitude: float, fs: float = 10_000.0, seconds: float = 10.0,
                  axis: int = 2) -> dict:
    t = np.arange(int(fs * seconds)) / fs
    columns = [np.zeros_like(t) for _ in range(3)]
    columns[axis] = amplitude * np.sin(2 * np.pi * f_hz * t)
    return {"sampling_rate_hz": fs, "x_m_s2": columns[0].tolist(), "y_m_s2": columns[1].tolist(),
            "z_m_s2": columns[2].tolist()}


@pytest.mark.parametrize("f_hz", [8.0, 31.5, 125.0, 1000.0])
def test_sinusoid_time_path_equals_spectrum_path(f_hz: float) -> None:
    """A sinusoid of amplitude 5 m/s^2: a_hw from the time history within 1 % of the spectrum
    path (one line of r.m.s. 5/sqrt 2), and the band table's 'a_hv' agrees too."""
    history = assess(_day({"name": "t", "duration_h": 1, "time_history": _sine_history(f_hz, 5.0)}))
    spectrum = assess(_day({"name": "t", "duration_h": 1, "spectrum": {
        "frequencies_hz": [f_hz], "x_m_s2": [0], "y_m_s2": [0], "z_m_s2": [5 / math.sqrt(2)]}}))
    a_t, a_s = history.tasks[0].a_hwz_m_s2, spectrum.tasks[0].a_hwz_m_s2
    assert a_s == pytest.approx(float(wh_magnitude(f_hz)) * 5 / math.sqrt(2), rel=1e-12)
    assert a_t == pytest.approx(a_s, rel=1e-2)
    assert history.tasks[0].a_hv_band_sum_m_s2 == pytest.approx(a_s, rel=1e-2)
    assert history.tasks[0].wh_filter_max_error < 1e-5


def test_time_history_band_table_finds_the_tone() -> None:
    """A tone at the exact 80 Hz band centre 10^1.9 Hz (Table B.6: Wh = 0.2024 there)."""
    result = assess(_day({"name": "t", "duration_h": 1,
                          "time_history": _sine_history(10 ** 1.9, 2.0)}))
    table = result.tasks[0].bands
    assert table.nominal_hz[0] == 6.3 and table.nominal_hz[-1] == 1250
    k = table.nominal_hz.index(80)
    assert table.unweighted_z_m_s2[k] == pytest.approx(2 / math.sqrt(2), rel=2e-3)
    assert table.weighted_z_m_s2[k] == pytest.approx(0.2024 * 2 / math.sqrt(2), rel=2e-3)
    assert max(table.unweighted_x_m_s2) == 0.0


# --- sensor axes, Eq. (4) ---------------------------------------------------------------------


def test_rotation_moves_axes_keeps_total_value() -> None:
    base = {"name": "t", "duration_h": 2, "time_history": _sine_history(40.0, 3.0, axis=0)}
    turned = dict(base, sensor_euler_deg={"alpha": 90, "beta": 0, "gamma": 90})
    plain, rotated = assess(_day(base)).tasks[0], assess(_day(turned)).tasks[0]
    assert rotated.sensor_rotated and not plain.sensor_rotated
    assert rotated.a_hwz_m_s2 == pytest.approx(plain.a_hwx_m_s2, rel=1e-9)
    assert rotated.a_hwx_m_s2 == pytest.approx(0.0, abs=1e-9)
    assert rotated.a_hv_m_s2 == pytest.approx(plain.a_hv_m_s2, rel=1e-9)


@pytest.mark.parametrize("kind", ["spectrum", "third_octave"])
def test_rotated_spectrum_turns_axis_powers_and_keeps_total_value(kind: str) -> None:
    """Values without phase, sensor axes (1, 2, 3) m/s^2 at 100 Hz (a line, or the 100 Hz band)
    turned by Eq. (4): for uncorrelated axes the handle-axis powers are a_hw,i^2 =
    sum_j R_ij^2 a_hw,j^2 with R = Rx Ry Rz (built here by scipy as intrinsic x-y'-z''), so each
    axis takes its share and a_hv and A(8) stay unchanged."""
    angles = (33.0, -70.0, 12.0)
    values = {"x_m_s2": [1.0], "y_m_s2": [2.0], "z_m_s2": [3.0]}
    task = {"name": "t", "duration_h": 1.0, kind: {
        ("frequencies_hz" if kind == "spectrum" else "band_centres_hz"): [LINE_HZ], **values}}
    turned = dict(task, sensor_euler_deg=dict(zip(("alpha", "beta", "gamma"), angles)))
    plain, rotated = assess(_day(task)), assess(_day(turned))
    r = Rotation.from_euler("XYZ", angles, degrees=True).as_matrix()
    sensor = np.array([getattr(plain.tasks[0], f"a_hw{a}_m_s2") for a in "xyz"])
    handle = [getattr(rotated.tasks[0], f"a_hw{a}_m_s2") for a in "xyz"]
    assert handle == pytest.approx(np.sqrt(r ** 2 @ sensor ** 2), rel=1e-12)
    assert rotated.a8_m_s2 == pytest.approx(plain.a8_m_s2, rel=1e-12)
    assert any("uncorrelated" in n for n in rotated.notes)


# --- transmitted vibration (model prediction) -------------------------------------------------


def test_weighted_response_single_line() -> None:
    f = np.array([10 ** 1.7, 100.0, 200.0])  # exact centres of the 50 and 100 Hz bands
    r = np.zeros((3, 2, 3))
    r[1, 0, :] = 1.0          # point "wrist": 1 m/s^2 r.m.s. at 100 Hz on every axis
    r[:, 1, 2] = [2.0, 0, 0]  # point "shoulder": 2 m/s^2 at 50.12 Hz on z
    out = weighted_response(f, r, ["wrist", "shoulder"])
    assert out.label == "model prediction, not an ISO 5349 quantity"
    assert out.points["wrist"].a_wx_m_s2 == pytest.approx(WH_100, rel=5e-4)
    assert out.points["wrist"].rss_m_s2 == pytest.approx(WH_100 * math.sqrt(3), rel=5e-4)
    assert out.points["shoulder"].a_wz_m_s2 == pytest.approx(2 * 0.3244, rel=5e-4)  # Table B.6, n=17
    peak = weighted_response(f, r, ["wrist", "shoulder"], magnitude="peak")
    assert peak.points["wrist"].rss_m_s2 == pytest.approx(out.points["wrist"].rss_m_s2 / math.sqrt(2))


def test_weighted_response_rejects_bad_shapes() -> None:
    with pytest.raises(InvalidModelError, match="n_frequencies"):
        weighted_response([1.0, 2.0], np.zeros((3, 1, 3)))
    with pytest.raises(InvalidModelError, match="point names"):
        weighted_response([1.0], np.zeros((1, 2, 3)), ["only one"])
    with pytest.raises(InvalidModelError, match="finite"):
        weighted_response([np.nan], np.zeros((1, 1, 3)))
