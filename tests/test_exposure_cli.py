"""``havsim exposure REQUEST.json [-o RESULT.json] [--csv BANDS.csv]`` (solver.exposure.cli)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from solver.exposure import ExposureResult
from solver.exposure.cli import CSV_COLUMNS, main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _write(tmp_path: Path, payload: dict) -> Path:
    path = tmp_path / "request.json"
    path.write_text(json.dumps(payload))
    return path


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("exposure-*.json")), ids=lambda p: p.name)
def test_examples_run(example: Path, tmp_path: Path) -> None:
    out, bands = tmp_path / "result.json", tmp_path / "bands.csv"
    assert main([str(example), "-o", str(out), "--csv", str(bands)]) == 0
    result = ExposureResult.model_validate_json(out.read_text())
    rows = list(csv.reader(io.StringIO(bands.read_text())))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) - 1 == sum(len(t.bands.nominal_hz) for t in result.tasks)
    assert {r[0] for r in rows[1:]} == {t.name for t in result.tasks}


def test_band_csv_carries_the_band_table(tmp_path: Path) -> None:
    """Band values x = 2 and 10 m/s^2 in the 16 and 125 Hz bands, z = 1 m/s^2 at 125 Hz: the CSV
    rows give the bands, the ISO 8041-1 Table B.6 factors (0.8958, 0.1270, to their 4 digits),
    the unweighted values and the weighted ones (factor times value) to the 6 digits written."""
    band = {"band_centres_hz": [16, 125], "x_m_s2": [2.0, 10.0], "y_m_s2": [0, 0], "z_m_s2": [0, 1.0]}
    request = _write(tmp_path, {"tasks": [{"name": "grinder", "duration_h": 2, "third_octave": band}]})
    table = tmp_path / "bands.csv"
    assert main([str(request), "-o", str(tmp_path / "r.json"), "--csv", str(table)]) == 0
    rows = list(csv.DictReader(io.StringIO(table.read_text())))
    column = {c: [float(r[c]) for r in rows] for c in CSV_COLUMNS[1:]}
    assert [r["task"] for r in rows] == ["grinder", "grinder"] and column["nominal_hz"] == [16.0, 125.0]
    assert column["wh_factor"] == pytest.approx([0.8958, 0.1270], abs=5e-5)
    assert column["unweighted_x_m_s2"] == [2.0, 10.0] and column["unweighted_z_m_s2"] == [0.0, 1.0]
    wh = column["wh_factor"]
    assert column["weighted_x_m_s2"] == pytest.approx([2.0 * wh[0], 10.0 * wh[1]], rel=1e-5)
    assert column["weighted_z_m_s2"] == pytest.approx([0.0, wh[1]], rel=1e-5)


def test_forestry_day_from_annex_e(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """ISO 5349-2 E.3 a_hv values given as one 100 Hz line each (|Wh| = 0.1602 at 10^2 Hz)."""
    tasks = [{"name": n, "duration_h": h, "spectrum": {
        "frequencies_hz": [100.0], "x_m_s2": [a / 0.16018], "y_m_s2": [0], "z_m_s2": [0]}}
        for n, a, h in (("brush saw", 4.6, 2), ("felling", 6.0, 1), ("stripping", 3.6, 2))]
    assert main([str(_write(tmp_path, {"tasks": tasks}))]) == 0
    captured = capsys.readouterr()
    result = ExposureResult.model_validate_json(captured.out)
    assert abs(result.a8_m_s2 - 3.6) <= 0.05
    assert "A(8) = 3.6" in captured.err


def test_invalid_request_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = {"tasks": [{"name": "t", "duration_h": -2, "third_octave": {
        "band_centres_hz": [16], "x_m_s2": [1], "y_m_s2": [1], "z_m_s2": [1]}}]}
    assert main([str(_write(tmp_path, bad))]) == 2
    err = capsys.readouterr().err
    assert "tasks.0.duration_h" in err and "greater than 0" in err


def test_missing_file_and_broken_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path / "nope.json")]) == 2
    assert "cannot read" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text("{\"tasks\": [")
    assert main([str(broken)]) == 2
    assert "invalid request" in capsys.readouterr().err


def test_unwritable_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ok = {"tasks": [{"name": "t", "duration_h": 1, "third_octave": {
        "band_centres_hz": [16], "x_m_s2": [1], "y_m_s2": [1], "z_m_s2": [1]}}]}
    assert main([str(_write(tmp_path, ok)), "-o", str(tmp_path / "no" / "dir" / "r.json")]) == 2
    assert "cannot write" in capsys.readouterr().err


@pytest.mark.parametrize("x_m_s2, printed, assessment", [(2.7903388027683165, "2.4996", "below action value"),
                                                          (5.5860359133672, "5.004", "above limit value")])
def test_the_summary_never_rounds_onto_a_threshold_it_is_not_on(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                                x_m_s2: float, printed: str, assessment: str) -> None:
    """"A(8) = 2.5 (below action value 2.5)" read as a contradiction: the figure gets the digits
    that keep it off the threshold."""
    band = {"band_centres_hz": [16], "x_m_s2": [x_m_s2], "y_m_s2": [0], "z_m_s2": [0]}
    assert main([str(_write(tmp_path, {"tasks": [{"name": "grinder", "duration_h": 8, "third_octave": band}]}))]) == 0
    summary = capsys.readouterr().err.splitlines()[-1]
    assert summary.startswith(f"A(8) = {printed} m/s^2 ({assessment};"), summary
