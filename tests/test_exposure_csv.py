"""CSV time histories (solver.exposure.csv_input), the fast JSON reader (json_input) and
``havsim exposure HISTORY.csv``.

Values are written with repr(float) or as short exact decimals, so the expected arrays are
known exactly; results are checked against closed forms (a tone's weighted r.m.s.
|Wh(f)| A / sqrt(2)) and CSV against JSON of the same numbers.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from solver.exposure import ExposureRequest, assess, csv_input
from solver.exposure.cli import main
from solver.exposure.csv_input import CsvInputError, csv_request, csv_task, read_time_history_csv
from solver.exposure.json_input import request_from_json
from solver.exposure.weighting import wh_magnitude

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "exposure-time-history.csv"
FS = 4000.0
N = 12_000  # 3 s: above the 2.75 s the 6.3 Hz band needs
TONE_HZ = 63.0  # 189 whole periods in 3 s


def _tone() -> np.ndarray:
    """(3, N): sine of amplitude 3, 0 and 4 m/s^2 on x, y, z, plus gravity 9.81 on z."""
    t = np.arange(N) / FS
    return np.array([3 * np.sin(2 * np.pi * TONE_HZ * t), np.zeros(N),
                     4 * np.sin(2 * np.pi * TONE_HZ * t + 1.0) + 9.81])


def _csv(samples: np.ndarray, header: str = "time [s],x,y,z", delimiter: str = ",",
         time: bool = True, decimal: str = ".") -> str:
    t = np.arange(samples.shape[1]) / FS
    columns = ([t] if time else []) + list(samples)
    rows = (delimiter.join(repr(float(v)).replace(".", decimal) for v in row) for row in zip(*columns))
    return header.replace(",", delimiter) + "\n" + "\n".join(rows) + "\n"


def _small(header: str, rows: list[str]) -> str:
    return "\n".join([header, *rows]) + "\n"


def _loc(exc: pytest.ExceptionInfo[CsvInputError]) -> tuple:
    [error] = exc.value.errors()
    return tuple(error["loc"])


# ---- reading ----------------------------------------------------------------------------------

@pytest.mark.parametrize("delimiter, decimal", [(",", "."), (";", "."), (";", ","), ("\t", "."), ("\t", ",")])
def test_delimiters_and_decimal_comma(delimiter: str, decimal: str) -> None:
    samples = _tone()
    history = read_time_history_csv(_csv(samples, delimiter=delimiter, decimal=decimal))
    assert np.array_equal(history.samples_m_s2, samples)
    assert history.sampling_rate_hz == pytest.approx(FS, rel=1e-12)
    assert history.first_line == 2


@pytest.mark.parametrize("names", [
    "x,y,z", "X,Y,Z", "ax,ay,az", "acc_x,acc_y,acc_z", "Acceleration X,Acceleration Y,Acceleration Z",
    "x [m/s^2],y [m/s^2],z [m/s^2]", "X (m/s²),Y (m/s²),Z (m/s²)", "x_m_s2,y_m_s2,z_m_s2",
    "x-axis,y-axis,z-axis", '"x","y","z"'])
def test_header_names(names: str) -> None:
    history = read_time_history_csv(_small(names, ["0.5,1.25,-2", "1,2,3"]))
    assert history.samples_m_s2.tolist() == [[0.5, 1.0], [1.25, 2.0], [-2.0, 3.0]]
    assert history.sampling_rate_hz is None


def test_columns_in_any_order_with_extra_columns_and_comments() -> None:
    text = _small("# exported by a meter\n# fs = 2 Hz\nz;temperature;y;t [ms];x",
                  ["3;20;2;0;1", "6;21;5;500;4"])
    history = read_time_history_csv(text)
    assert history.samples_m_s2.tolist() == [[1.0, 4.0], [2.0, 5.0], [3.0, 6.0]]
    assert history.sampling_rate_hz == pytest.approx(2.0, rel=1e-12)  # steps of 500 ms
    assert history.first_line == 4


def test_explicit_column_names() -> None:
    text = _small("Zeit,Ch1,Ch2,Ch3", ["0,1,2,3", "0.25,4,5,6"])
    history = read_time_history_csv(text, {"x": "Ch1", "y": "Ch2", "z": "Ch3", "time": "Zeit"})
    assert history.samples_m_s2.tolist() == [[1.0, 4.0], [2.0, 5.0], [3.0, 6.0]]
    assert history.sampling_rate_hz == pytest.approx(4.0)


def test_numbers_json_does_not_spell_take_the_exact_path() -> None:
    text = _small("x,y,z", ["+1.5, .5 ,5.", "1e0,-0.25,\"2\"", "\r"]).replace("\n", "\r\n")
    history = read_time_history_csv(text)
    assert history.samples_m_s2.tolist() == [[1.5, 1.0], [0.5, -0.25], [5.0, 2.0]]


def test_reader_works_without_simdjson(monkeypatch: pytest.MonkeyPatch) -> None:
    samples = _tone()
    monkeypatch.setattr(csv_input, "simdjson", None)
    assert np.array_equal(read_time_history_csv(_csv(samples, delimiter=";", decimal=",")).samples_m_s2,
                          samples)


# ---- bad files: each error names the line and column, or the parameter -------------------------

@pytest.mark.parametrize("rows, loc, kind", [
    (["1,2,3", "4,abc,6"], ("csv", 3, "y"), "csv_cell"),
    (["1,2,3", "4,,6"], ("csv", 3, "y"), "csv_cell"),
    (["1,2,3", "4,[5],6"], ("csv", 3, "y"), "csv_cell"),
    (["1,2,3", "4,5,NaN"], ("csv", 3, "z"), "finite_number"),
    (["1,2,3", "inf,5,6"], ("csv", 3, "x"), "finite_number"),
    (["1,2,3", "4,5", "7,8,9"], ("csv", 3), "csv_row_length"),
    (["1,2,3", "4,5,6,7", "7,8"], ("csv", 3), "csv_row_length"),
    (["1,2,3", "", "7,8,9"], ("csv", 3), "csv_row_length"),
])
def test_bad_cells_and_rows(rows: list[str], loc: tuple, kind: str) -> None:
    with pytest.raises(CsvInputError) as exc:
        read_time_history_csv(_small("x,y,z", rows))
    assert _loc(exc) == loc
    assert exc.value.errors()[0]["type"] == kind


def test_bad_cell_message_names_line_and_column() -> None:
    with pytest.raises(CsvInputError, match=r"line 4, column 'y \[m/s\^2\]': 'oops' is not a number"):
        read_time_history_csv(_small("x [m/s^2];y [m/s^2];z [m/s^2]", ["1;2;3", "1;2;3", "1;oops;3"]))


@pytest.mark.parametrize("header, loc, words", [
    ("x,y,acc", ("csv", "header"), "no column for the z axis"),
    ("x y z", ("csv", "header"), "one column"),
    ("x,y,z,ax", ("csv", "header"), "both name the x axis"),
    ("x [g],y [g],z [g]", ("csv", "x [g]"), "in g"),
    ("t [min],x,y,z", ("csv", "t [min]"), "time must be in s or ms"),
])
def test_bad_headers(header: str, loc: tuple, words: str) -> None:
    rows = ["0,1,2,3", "1,4,5,6"] if header.count(",") == 3 else ["1,2,3", "4,5,6"]
    with pytest.raises(CsvInputError, match=words) as exc:
        read_time_history_csv(_small(header, rows))
    assert _loc(exc) == loc


def test_unknown_explicit_column() -> None:
    with pytest.raises(CsvInputError) as exc:
        read_time_history_csv(_small("a,b,c", ["1,2,3"]), {"x": "a", "y": "b", "z": "nope"})
    assert _loc(exc) == ("z_column",)


@pytest.mark.parametrize("edit, row", [(lambda t: np.delete(t, 500), 500),        # a missing sample
                                       (lambda t: np.insert(t, 9000, t[9000] - 0.5 / FS), 9000),  # one too many
                                       (lambda t: t + np.where(np.arange(t.size) == 500, 0.3 / FS, 0.0), 500),
                                       (lambda t: t + np.where(np.arange(t.size) == 500, 0.6 / FS, 0.0), 500)])
def test_uneven_time_column_names_the_row(edit, row: int) -> None:
    text = "t,x,y,z\n" + "\n".join(f"{float(v)!r},0,0,0" for v in edit(np.arange(N) / FS))
    with pytest.raises(CsvInputError, match="evenly spaced") as exc:
        read_time_history_csv(text)
    assert _loc(exc) == ("csv", 2 + row, "t")  # data row `row` is file line 2 + row


def test_time_stamps_rounded_below_half_a_step_are_read() -> None:
    """A 4 kHz record written with times to 0.1 ms (steps of 0.2 and 0.3 ms) is evenly sampled."""
    text = "t,x,y,z\n" + "\n".join(f"{k / FS:.4f},0,0,0" for k in range(N))
    assert read_time_history_csv(text).sampling_rate_hz == pytest.approx(FS, rel=1e-4)


def test_decreasing_time_column() -> None:
    with pytest.raises(CsvInputError) as exc:
        read_time_history_csv(_small("t,x,y,z", ["0.2,1,1,1", "0.1,1,1,1", "0.0,1,1,1"]))
    assert _loc(exc) == ("csv", 3, "t")


def test_too_few_samples() -> None:
    with pytest.raises(CsvInputError) as exc:
        read_time_history_csv(_small("x,y,z", ["1,2,3"]))
    assert _loc(exc) == ("csv", 2)
    short = _csv(_tone()[:, :4000])  # 1 s: the 6.3 Hz band needs 2.75 s
    with pytest.raises(CsvInputError, match="2.75 s") as exc:
        csv_task(short, name="t", duration_h=1)
    assert _loc(exc) == ("csv", "x")


def test_sampling_rate_rules() -> None:
    samples = _tone()
    with pytest.raises(CsvInputError) as exc:
        csv_task(_csv(samples, header="x,y,z", time=False), name="t", duration_h=1)
    assert _loc(exc) == ("sampling_rate_hz",)
    with pytest.raises(CsvInputError, match="disagrees") as exc:
        csv_task(_csv(samples), name="t", duration_h=1, sampling_rate_hz=4100.0)
    assert _loc(exc) == ("sampling_rate_hz",)
    low = _csv(samples, header="x,y,z", time=False)
    with pytest.raises(CsvInputError, match="2825") as exc:
        csv_task(low, name="t", duration_h=1, sampling_rate_hz=2800.0)
    assert _loc(exc) == ("sampling_rate_hz",)
    slow_clock = "t,x,y,z\n" + "\n".join(f"{i / 2800!r},0,0,0" for i in range(9000))
    with pytest.raises(CsvInputError, match="2825") as exc:
        csv_task(slow_clock, name="t", duration_h=1)
    assert _loc(exc) == ("csv", "t")  # the rate came from the time column


def test_task_parameters_are_validated_by_name() -> None:
    with pytest.raises(CsvInputError) as exc:
        csv_task(_csv(_tone()), name="t", duration_h=-1)
    assert _loc(exc) == ("duration_h",)
    with pytest.raises(CsvInputError) as exc:
        csv_task(_csv(_tone()), name="t", duration_h=1, sensor_euler_deg={"alpha": 0, "beta": 0, "gamma": 200})
    assert _loc(exc) == ("sensor_euler_deg", "gamma")


# ---- results: closed form, and CSV = JSON --------------------------------------------------------

def test_tone_from_csv_matches_closed_form() -> None:
    task = assess(csv_request(_csv(_tone()), name="tone", duration_h=2.0)).tasks[0]
    wh = float(wh_magnitude(TONE_HZ))
    assert task.a_hwx_m_s2 == pytest.approx(wh * 3 / math.sqrt(2), rel=5e-3)
    assert task.a_hwy_m_s2 == pytest.approx(0.0, abs=1e-12)
    assert task.a_hwz_m_s2 == pytest.approx(wh * 4 / math.sqrt(2), rel=5e-3)  # gravity blocked
    assert task.partial_a8_m_s2 == pytest.approx(task.a_hv_m_s2 * 0.5, rel=1e-12)


def _json(samples: np.ndarray, **extra: object) -> str:
    """The same numbers as :func:`_csv` writes (repr of each float), as an ExposureRequest."""
    axes = ", ".join(f'"{k}_m_s2": [{", ".join(repr(float(v)) for v in a)}]' for k, a in zip("xyz", samples))
    task = {"name": "tone", "duration_h": 2.0, **extra}
    return (json.dumps({"tasks": [task]})[:-3] + f', "time_history": {{"sampling_rate_hz": {FS!r}, {axes}}}}}]}}')


def _figures(result) -> np.ndarray:
    task = result.tasks[0]
    return np.array([result.a8_m_s2, task.a_hwx_m_s2, task.a_hwy_m_s2, task.a_hwz_m_s2,
                     *task.bands.weighted_x_m_s2, *task.bands.unweighted_z_m_s2])


@pytest.mark.parametrize("delimiter, decimal", [(",", "."), (";", ",")])
def test_csv_and_json_of_the_same_samples_agree(delimiter: str, decimal: str) -> None:
    samples = _tone() + np.random.default_rng(1).standard_normal((3, N))
    angles = {"alpha": 10.0, "beta": -20.0, "gamma": 90.0}
    from_csv = assess(csv_request(_csv(samples, delimiter=delimiter, decimal=decimal), name="tone",
                                  duration_h=2.0, sensor_euler_deg=angles))
    text = _json(samples, sensor_euler_deg=angles)
    from_fast_json = assess(request_from_json(text))
    from_pydantic = assess(ExposureRequest.model_validate_json(text))
    assert np.max(np.abs(_figures(from_csv) / _figures(from_pydantic) - 1.0)) <= 1e-9
    assert np.max(np.abs(_figures(from_fast_json) / _figures(from_pydantic) - 1.0)) <= 1e-9


# ---- the fast JSON reader keeps the model's errors -------------------------------------------

def _error_locs(text: str) -> list[tuple]:
    with pytest.raises(Exception) as exc:
        request_from_json(text)
    return [tuple(e["loc"]) for e in exc.value.errors()]


def test_fast_json_reads_axes_into_arrays() -> None:
    request = request_from_json(_json(_tone()))
    history = request.tasks[0].time_history
    assert isinstance(history.x_m_s2, np.ndarray) and np.array_equal(history.z_m_s2, _tone()[2])


@pytest.mark.parametrize("mutate, loc", [
    (lambda s: s.replace('"x_m_s2": [0.0,', '"x_m_s2": [null,', 1), ("tasks", 0, "time_history", "x_m_s2", 0)),
    (lambda s: s.replace('"y_m_s2": [0.0,', '"y_m_s2": [[0.0],', 1), ("tasks", 0, "time_history", "y_m_s2", 0)),
    (lambda s: s.replace('"duration_h": 2.0', '"duration_h": -2.0'), ("tasks", 0, "duration_h")),
    (lambda s: s.replace('"z_m_s2": [', '"z_m_s2": [1e999, ', 1), ("tasks", 0, "time_history", "z_m_s2", 0)),
])
def test_fast_json_errors_as_the_model_reports_them(mutate, loc: tuple) -> None:
    text = mutate(_json(_tone()))
    assert _error_locs(text) == [loc]
    with pytest.raises(Exception) as exc:
        ExposureRequest.model_validate_json(text)
    assert [tuple(e["loc"]) for e in exc.value.errors()] == [loc]


def test_nested_one_element_lists_are_not_taken_as_samples() -> None:
    rows = ", ".join(f"[{float(v)!r}]" for v in _tone()[0])
    text = _json(_tone()).replace('"x_m_s2": [', f'"x_m_s2": [{rows}], "unused": [', 1)
    assert ("tasks", 0, "time_history", "x_m_s2", 0) in _error_locs(text)


def test_fast_json_falls_back_for_brackets_in_strings() -> None:
    plain = assess(request_from_json(_json(_tone()))).a8_m_s2
    assert assess(request_from_json(_json(_tone()).replace('"tone"', '"tone [left]"'))).a8_m_s2 == plain
    assert assess(ExposureRequest.model_validate_json(_json(_tone()))).a8_m_s2 == plain


def test_a_repeated_key_keeps_the_last_value_as_json_does() -> None:
    """simdjson's lookup finds a repeated key's first value; the reader must agree with
    json.loads and the model, which keep the last."""
    text = _json(_tone()).replace('"duration_h": 2.0', '"duration_h": 2.0, "duration_h": 8.0')
    assert request_from_json(text).tasks[0].duration_h == 8.0
    assert ExposureRequest.model_validate_json(text).tasks[0].duration_h == 8.0

# ---- command line ------------------------------------------------------------------------------

def test_cli_reads_a_csv_time_history(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "grinder.csv"
    path.write_text(_csv(_tone(), delimiter="\t", decimal=","))
    out = tmp_path / "result.json"
    assert main([str(path), "--duration-h", "2", "--sensor-euler-deg", "0", "0", "90", "-o", str(out)]) == 0
    task = json.loads(out.read_text())["tasks"][0]
    wh = float(wh_magnitude(TONE_HZ))
    assert task["name"] == "grinder" and task["sensor_rotated"]
    assert task["a_hwy_m_s2"] == pytest.approx(wh * 3 / math.sqrt(2), rel=5e-3)  # x turned onto y
    assert "grinder: a_hv" in capsys.readouterr().err


def test_cli_reports_csv_errors_and_option_misuse(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(_small("x,y,z", ["1,2,3", "4,x5,6"]))
    assert main([str(bad), "--duration-h", "1", "--sampling-rate-hz", "5000"]) == 2
    assert "csv.3.y: line 3, column 'y'" in capsys.readouterr().err
    assert main([str(bad)]) == 2
    assert "--duration-h" in capsys.readouterr().err
    request = tmp_path / "request.json"
    request.write_text(_json(_tone()))
    assert main([str(request), "--duration-h", "1"]) == 2
    assert "--duration-h describes the task of a CSV" in capsys.readouterr().err
    assert main([str(bad), "--duration-h", "1", "--column", "x"]) == 2
    assert "ROLE=NAME" in capsys.readouterr().err


def test_example_file(tmp_path: Path) -> None:
    """examples/exposure-time-history.csv: 2.8 s at 4 kHz, 63 Hz tones of 6, 4, 5 m/s^2 plus
    harmonics and noise: read at its rate and length, and through the command line the band
    table's 63 Hz band holds the tones' weighted power sqrt(6^2 + 4^2 + 5^2) |Wh| / sqrt(2)
    within 5 %."""
    assert EXAMPLE.stat().st_size < 300_000
    history = read_time_history_csv(EXAMPLE.read_bytes())
    assert history.sampling_rate_hz == pytest.approx(4000.0, rel=1e-9)
    assert history.samples_m_s2.shape == (3, 11_200)
    out = tmp_path / "r.json"
    assert main([str(EXAMPLE), "--duration-h", "2.5", "-o", str(out)]) == 0
    task = json.loads(out.read_text())["tasks"][0]
    band = task["bands"]["nominal_hz"].index(63.0)
    in_band = math.sqrt(sum(task["bands"][f"weighted_{a}_m_s2"][band] ** 2 for a in "xyz"))
    assert in_band == pytest.approx(math.sqrt(77) * float(wh_magnitude(63.0)) / math.sqrt(2), rel=0.05)
