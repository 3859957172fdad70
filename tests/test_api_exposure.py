"""``POST /v1/exposure`` over a real uvicorn server (embedded back end): JSON and CSV bodies,
the band table as CSV, and the 4xx problems naming the field, the CSV line and column, or the
query parameter."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from conftest import Api, make_settings
from solver.exposure.weighting import wh_magnitude
from test_api import assert_problem

FS = 4000.0
N = 12_000
TONE_HZ = 63.0  # 189 whole periods in 3 s
WH = float(wh_magnitude(TONE_HZ))
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "exposure-time-history.csv"


@pytest.fixture
def api(tmp_path: Path, start_api: Callable[..., Api]) -> Api:
    return start_api(make_settings("sqlite", tmp_path))


def _samples() -> np.ndarray:
    """(3, N): tone of amplitude 3 on x, 4 on z (plus gravity), nothing on y."""
    t = np.arange(N) / FS
    return np.array([3 * np.sin(2 * np.pi * TONE_HZ * t), np.zeros(N),
                     4 * np.sin(2 * np.pi * TONE_HZ * t + 1.0) + 9.81])


def _csv(samples: np.ndarray, delimiter: str = ",", decimal: str = ".") -> bytes:
    t = np.arange(samples.shape[1]) / FS
    rows = (delimiter.join(repr(float(v)).replace(".", decimal) for v in row) for row in zip(t, *samples))
    header = delimiter.join(["time [s]", "x [m/s^2]", "y [m/s^2]", "z [m/s^2]"])
    return (header + "\n" + "\n".join(rows) + "\n").encode()


def _json(samples: np.ndarray) -> dict[str, Any]:
    history = {"sampling_rate_hz": FS, **{f"{k}_m_s2": a.tolist() for k, a in zip("xyz", samples)}}
    return {"tasks": [{"name": "task", "duration_h": 2.0, "time_history": history}]}


def _post_csv(api: Api, body: bytes, **params: Any):
    return api.alice.post("/v1/exposure", content=body, params=params, headers={"Content-Type": "text/csv"})


def _field(response) -> str:
    body = assert_problem(response, 422, "validation-error")
    return body["errors"][0]["field"]


def test_csv_upload_gives_the_tone_closed_form(api: Api) -> None:
    r = _post_csv(api, _csv(_samples()), duration_h=2.0, name="grinder")
    assert r.status_code == 200, r.text
    result = r.json()
    task = result["tasks"][0]
    assert task["name"] == "grinder" and task["input_kind"] == "time_history"
    assert task["a_hwx_m_s2"] == pytest.approx(WH * 3 / math.sqrt(2), rel=5e-3)
    assert task["a_hwz_m_s2"] == pytest.approx(WH * 4 / math.sqrt(2), rel=5e-3)
    assert task["a_hv_m_s2"] == pytest.approx(WH * 5 / math.sqrt(2), rel=5e-3)
    assert result["a8_m_s2"] == pytest.approx(task["a_hv_m_s2"] * math.sqrt(2.0 / 8.0), rel=1e-12)


def test_csv_and_json_over_http_agree(api: Api) -> None:
    samples = _samples() + np.random.default_rng(2).standard_normal((3, N))
    from_json = api.alice.post("/v1/exposure", json=_json(samples)).json()
    from_csv = _post_csv(api, _csv(samples, ";", ","), duration_h=2.0).json()
    a, b = from_json["tasks"][0], from_csv["tasks"][0]
    for key in ("a_hwx_m_s2", "a_hwy_m_s2", "a_hwz_m_s2", "a_hv_m_s2", "a_hv_band_sum_m_s2"):
        assert b[key] == pytest.approx(a[key], rel=1e-9), key
    assert np.allclose(b["bands"]["weighted_z_m_s2"], a["bands"]["weighted_z_m_s2"], rtol=1e-9, atol=0)
    assert from_csv["a8_m_s2"] == pytest.approx(from_json["a8_m_s2"], rel=1e-9)


def test_csv_with_sensor_angles_and_band_table_as_csv(api: Api) -> None:
    body = _csv(_samples())
    turned = _post_csv(api, body, duration_h=1.0, sensor_euler_deg="0,0,90").json()["tasks"][0]
    assert turned["sensor_rotated"] is True
    assert turned["a_hwy_m_s2"] == pytest.approx(WH * 3 / math.sqrt(2), rel=5e-3)  # x onto y
    assert turned["a_hwx_m_s2"] == pytest.approx(0.0, abs=1e-9)
    table = api.alice.post("/v1/exposure", content=body, params={"duration_h": 1.0},
                           headers={"Content-Type": "text/csv", "Accept": "text/csv"})
    assert table.headers["content-type"].startswith("text/csv")
    rows = {float(r["nominal_hz"]): r for r in csv.DictReader(io.StringIO(table.text))}
    assert float(rows[63.0]["unweighted_x_m_s2"]) == pytest.approx(3 / math.sqrt(2), rel=1e-3)


def test_the_example_file_uploads(api: Api) -> None:
    r = _post_csv(api, EXAMPLE.read_bytes(), duration_h=2.5, name="example")
    assert r.status_code == 200, r.text
    assert r.json()["tasks"][0]["wh_filter_max_error"] < 0.01  # 4 kHz: 0.19 % (docs/exposure.md)


BAD_UPLOADS = [
    (b"x,y,z\n1,2,3\n4,abc,6\n", {"duration_h": 1, "sampling_rate_hz": 5000}, "csv.3.y"),
    (b"x,y,z\n1,2,3\n4,5,nan\n", {"duration_h": 1, "sampling_rate_hz": 5000}, "csv.3.z"),
    (b"x,y,z\n1,2,3\n4,5\n", {"duration_h": 1, "sampling_rate_hz": 5000}, "csv.3"),
    (b"x,y,acc\n1,2,3\n", {"duration_h": 1, "sampling_rate_hz": 5000}, "csv.header"),
    (b"t,x,y,z\n0,1,2,3\n0.1,1,2,3\n0.2,1,2,3\n0.35,1,2,3\n0.45,1,2,3\n", {"duration_h": 1}, "csv.5.t"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": 1}, "sampling_rate_hz"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": 1, "sampling_rate_hz": 2000}, "sampling_rate_hz"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": 1, "sampling_rate_hz": 5000}, "csv.x"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"sampling_rate_hz": 5000}, "duration_h"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": "two"}, "duration_h"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": 1, "sensor_euler_deg": "0,90"}, "sensor_euler_deg"),
    (b"Ch1,Ch2,Ch3\n1,2,3\n4,5,6\n", {"duration_h": 1, "x_column": "Ch9"}, "x_column"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": 1, "sampling_rate_hz": 5000, "highest_band": 100}, "highest_band"),
    (b"x,y,z\n1,2,3\n4,5,6\n", {"duration_h": 1, "sampling_rate_hz": 5000, "tenant_id": "x"}, "tenant_id"),
]
"""(CSV body, query parameters, the field the 422 must name)."""


def test_bad_csv_uploads_are_422_naming_the_place(api: Api) -> None:
    """One server for all cases (each would otherwise start its own)."""
    got = [_field(_post_csv(api, body, **params)) for body, params, _ in BAD_UPLOADS]
    assert got == [field for _, _, field in BAD_UPLOADS]


def test_json_errors_still_name_the_field(api: Api) -> None:
    request = _json(_samples()[:, :100])
    request["tasks"][0]["time_history"]["x_m_s2"][3] = "a"
    assert _field(api.alice.post("/v1/exposure", json=request)) == "tasks.0.time_history.x_m_s2.3"
    broken = api.alice.post("/v1/exposure", content=b'{"tasks": [', headers={"Content-Type": "application/json"})
    assert assert_problem(broken, 422, "validation-error")["errors"][0]["error_type"] == "json_invalid"
    with_params = api.alice.post("/v1/exposure", json=_json(_samples()), params={"duration_h": 1})
    assert _field(with_params) == "duration_h"
    beyond_64_bits = json.dumps(_json(_samples()[:, :100])).replace('"duration_h": 2.0', '"duration_h": ' + "9" * 30)
    huge = api.alice.post("/v1/exposure", content=beyond_64_bits.encode(), headers={"Content-Type": "application/json"})
    assert _field(huge) == "tasks.0.duration_h"


def test_media_type_and_auth(api: Api) -> None:
    r = api.alice.post("/v1/exposure", content=b"\x89PNG", headers={"Content-Type": "image/png"})
    assert assert_problem(r, 415, "unsupported-media-type")["detail"].startswith("Content-Type 'image/png'")
    anonymous = api.anonymous.post("/v1/exposure", content=_csv(_samples()), params={"duration_h": 1},
                                   headers={"Content-Type": "text/csv"})
    assert_problem(anonymous, 401, "unauthorized")


def test_an_unacceptable_accept_is_406_before_the_body_is_assessed(api: Api) -> None:
    """Neither JSON nor CSV acceptable: 406 at once, whatever the body (here one that would be a
    422), instead of after the assessment."""
    r = api.alice.post("/v1/exposure", json={"tasks": []}, headers={"Accept": "image/png"})
    assert_problem(r, 406, "not-acceptable")


def test_openapi_documents_both_bodies(api: Api) -> None:
    spec = api.alice.get("/openapi.json").json()
    operation = spec["paths"]["/v1/exposure"]["post"]
    content = operation["requestBody"]["content"]
    assert content["application/json"]["schema"] == {"$ref": "#/components/schemas/ExposureRequest"}
    assert "text/csv" in content
    assert {"ExposureRequest", "Task", "TimeHistory"} <= set(spec["components"]["schemas"])
    assert {p["name"] for p in operation["parameters"]} >= {"duration_h", "sampling_rate_hz", "sensor_euler_deg"}
    assert json.dumps(spec)  # serialisable as served
