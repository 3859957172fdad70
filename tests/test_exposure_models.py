"""Bad exposure requests are validation errors that name the field and state the bound."""

from __future__ import annotations

import json
import math

import pytest
from pydantic import ValidationError

from solver.exposure import ExposureRequest
from solver.exposure.models import MAX_SAMPLES


def _history(fs: float = 10_000.0, seconds: float = 3.0, **extra) -> dict:
    n = int(fs * seconds)
    return {"sampling_rate_hz": fs, "x_m_s2": [0.0] * n, "y_m_s2": [0.0] * n, "z_m_s2": [0.0] * n,
            **extra}


def _request(**task) -> dict:
    return {"tasks": [{"name": "grinding", "duration_h": 2.0, **task}]}


def _errors(payload: dict | str) -> list[tuple[str, str]]:
    with pytest.raises(ValidationError) as info:
        if isinstance(payload, str):
            ExposureRequest.model_validate_json(payload)
        else:
            ExposureRequest.model_validate(payload)
    return [(".".join(str(p) for p in e["loc"]), e["msg"]) for e in info.value.errors()]


def test_valid_request_passes() -> None:
    request = ExposureRequest.model_validate(_request(time_history=_history()))
    assert request.tasks[0].input_kind() == "time_history"


def test_sampling_rate_too_low_for_1250_hz_band() -> None:
    [(loc, msg)] = _errors(_request(time_history=_history(fs=2800.0)))
    assert loc == "tasks.0.time_history.sampling_rate_hz"
    assert "2825" in msg and "1250 Hz band" in msg


def test_sampling_rate_for_a_wider_band_table() -> None:
    [(loc, msg)] = _errors(_request(time_history=_history(fs=4000.0, highest_band_hz=2000)))
    assert loc == "tasks.0.time_history.sampling_rate_hz" and "4477.4 Hz" in msg
    ExposureRequest.model_validate(_request(time_history=_history(fs=4500.0, highest_band_hz=2000)))


def test_nan_samples_rejected() -> None:
    payload = _request(time_history=_history())
    payload["tasks"][0]["time_history"]["y_m_s2"][7] = math.nan
    [(loc, msg)] = _errors(payload)
    assert loc == "tasks.0.time_history.y_m_s2.7" and "finite" in msg
    text = json.dumps(_request(time_history=_history())).replace('"y_m_s2": [0.0', '"y_m_s2": [NaN')
    [(loc, msg)] = _errors(text)
    assert loc == "tasks.0.time_history.y_m_s2.0" and "finite" in msg


def test_negative_and_too_long_durations() -> None:
    [(loc, msg)] = _errors({"tasks": [{"name": "t", "duration_h": -1.0,
                                       "time_history": _history()}]})
    assert loc == "tasks.0.duration_h" and "greater than 0" in msg
    [(loc, msg)] = _errors({"tasks": [{"name": "t", "duration_h": 25.0,
                                       "time_history": _history()}]})
    assert loc == "tasks.0.duration_h" and "24" in msg
    day = {"tasks": [{"name": f"t{i}", "duration_h": 9.0, "time_history": _history()}
                     for i in range(3)]}
    [(loc, msg)] = _errors(day)
    assert loc == "tasks" and "27 h" in msg and "24 h" in msg


def test_mismatched_axis_lengths() -> None:
    payload = _request(time_history=_history())
    payload["tasks"][0]["time_history"]["z_m_s2"].pop()
    [(loc, msg)] = _errors(payload)
    assert loc == "tasks.0.time_history.z_m_s2" and "29999" in msg and "30000" in msg
    [(loc, msg)] = _errors(_request(spectrum={"frequencies_hz": [10, 20], "x_m_s2": [1, 1],
                                              "y_m_s2": [1], "z_m_s2": [1, 1]}))
    assert loc == "tasks.0.spectrum.y_m_s2"


def test_record_too_short_for_lowest_band() -> None:
    [(loc, msg)] = _errors(_request(time_history=_history(seconds=2.0)))
    assert loc == "tasks.0.time_history.x_m_s2" and "2.75 s" in msg


def test_band_range_must_cover_iso_5349() -> None:
    [(loc, msg)] = _errors(_request(time_history=_history(highest_band_hz=1000)))
    assert loc == "tasks.0.time_history.highest_band_hz" and "1250" in msg
    [(loc, _)] = _errors(_request(time_history=_history(lowest_band_hz=7)))
    assert loc == "tasks.0.time_history.lowest_band_hz"


def test_too_many_samples() -> None:
    n = MAX_SAMPLES + 1
    payload = _request(time_history={"sampling_rate_hz": 10_000.0, "x_m_s2": [0.0] * n,
                                     "y_m_s2": [0.0] * 3, "z_m_s2": [0.0] * 3})
    locs = [loc for loc, _ in _errors(payload)]
    assert "tasks.0.time_history.x_m_s2" in locs


def test_third_octave_centres_validated() -> None:
    [(loc, msg)] = _errors(_request(third_octave={"band_centres_hz": [16, 22], "x_m_s2": [1, 1],
                                                  "y_m_s2": [1, 1], "z_m_s2": [1, 1]}))
    assert loc == "tasks.0.third_octave.band_centres_hz" and "22 Hz" in msg
    [(loc, _)] = _errors(_request(third_octave={"band_centres_hz": [20, 16], "x_m_s2": [1, 1],
                                                "y_m_s2": [1, 1], "z_m_s2": [1, 1]}))
    assert loc == "tasks.0.third_octave.band_centres_hz"
    ExposureRequest.model_validate(_request(third_octave={
        "band_centres_hz": [6.3, 7.943, 1258.9], "x_m_s2": [1, 1, 1], "y_m_s2": [1, 1, 1],
        "z_m_s2": [1, 1, 1]}))


def test_spectrum_bounds() -> None:
    [(loc, _)] = _errors(_request(spectrum={"frequencies_hz": [20, 10], "x_m_s2": [1, 1],
                                            "y_m_s2": [1, 1], "z_m_s2": [1, 1]}))
    assert loc == "tasks.0.spectrum.frequencies_hz"
    [(loc, msg)] = _errors(_request(spectrum={"frequencies_hz": [10], "x_m_s2": [-1],
                                              "y_m_s2": [1], "z_m_s2": [1]}))
    assert loc == "tasks.0.spectrum.x_m_s2.0" and "greater than or equal to 0" in msg


def test_exactly_one_input_and_no_extra_fields() -> None:
    [(loc, msg)] = _errors(_request())
    assert loc == "tasks.0" and "exactly one of time_history, spectrum, third_octave" in msg
    both = _request(time_history=_history(), spectrum={"frequencies_hz": [10], "x_m_s2": [1],
                                                       "y_m_s2": [1], "z_m_s2": [1]})
    [(loc, msg)] = _errors(both)
    assert "got 2" in msg
    [(loc, _)] = _errors(_request(time_history=_history(), acceleration=3))
    assert loc == "tasks.0.acceleration"


def test_task_names_unique() -> None:
    task = {"name": "same", "duration_h": 1, "spectrum": {"frequencies_hz": [10], "x_m_s2": [1],
                                                          "y_m_s2": [1], "z_m_s2": [1]}}
    [(loc, msg)] = _errors({"tasks": [task, task]})
    assert loc == "tasks" and "unique" in msg


@pytest.mark.parametrize("change, loc", [
    ({"duration_h": "2"}, "tasks.0.duration_h"),
    ({"duration_h": True}, "tasks.0.duration_h"),
    ({"time_history": _history(sampling_rate_hz="10000")}, "tasks.0.time_history.sampling_rate_hz"),
])
def test_a_number_given_as_another_type_is_refused(change: dict, loc: str) -> None:
    """No coercion: a string or a boolean for a number is an error naming the field (JSON and
    Python input alike); an integer is a number."""
    payload = {"tasks": [{"name": "grinding", "duration_h": 2, "time_history": _history(), **change}]}
    assert loc in [l for l, _ in _errors(payload)] and loc in [l for l, _ in _errors(json.dumps(payload))]
    assert ExposureRequest.model_validate(_request(time_history=_history(), duration_h=2)).tasks[0].duration_h == 2.0
