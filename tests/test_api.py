"""The HTTP API over a real uvicorn server, on both back ends (no worker: jobs stay queued unless a
test finishes one through the store, as a worker would)."""

from __future__ import annotations

import base64
import csv
import io
import json
import math
import socket
import subprocess
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Iterator

import httpx
import pytest
import redis
import yaml

from conftest import COARSE, KEYS, Api, free_port, make_settings
from solver.request import SimulationRequest
from solver.result import (FingerContact, GripResult, HarmonicPoint, HarmonicResult, PointTransmissibility, PressureMap,
                           Provenance, SimulationResult, SweepAccuracy)
from worker.store import Store

HARMONIC = {"grip_force_n": 30, "mesh": {"resolution": "coarse"}, "analyses": ["grip", "harmonic"],
            "harmonic": {"frequencies_hz": [10.0, 20.0, 40.0]}}
FREQS = [10.0, 20.0, 40.0]


def closed_form_t(f: float, f0: float) -> float:
    """Transmissibility of an undamped base-excited oscillator, |1 / (1 - (f/f0)^2)|."""
    return abs(1.0 / (1.0 - (f / f0) ** 2))


def harmonic_result(request: dict[str, Any]) -> SimulationResult:
    """A valid result document whose transmissibility is a known closed form."""
    points = {}
    for name, f0 in (("wrist", 25.0), ("shoulder", 30.0)):
        t = [closed_form_t(f, f0) for f in FREQS]
        points[name] = HarmonicPoint(
            landmark=name, position_mm=[0.0, 0.0, 100.0],
            transmissibility=PointTransmissibility(x=t, y=[v / 2 for v in t], z=[v / 4 for v in t], rss=t),
            phase_deg=PointTransmissibility(x=[0.0] * 3, y=[0.0] * 3, z=[0.0] * 3, rss=[0.0] * 3),
            transfer_real=[[[0.0] * 3] * 3] * 3, transfer_imag=[[[0.0] * 3] * 3] * 3)
    return SimulationResult(
        request=SimulationRequest.model_validate(request),
        provenance=Provenance(model_version="0.1.0", parameter_set="wang2022", parameter_set_version="1",
                              parameters={}, mesh_resolution="coarse", node_count=10, element_count=1,
                              dof_count=30, timings_s={}),
        harmonic=HarmonicResult(frequencies_hz=FREQS, acceleration_m_s2=16.0, points=points,
                                accuracy=SweepAccuracy(method="direct", basis_size=0, check_frequencies_hz=[],
                                                       max_relative_error=0.0, tolerance=0.01,
                                                       fell_back_to_direct=False)))


def grip_result(request: dict[str, Any]) -> SimulationResult:
    """A valid result document of a grip step alone, with a 1 x 2 pressure map."""
    finger = FingerContact(contact_force_n=30.0, max_pressure_kpa=2.0, sensor_peak_pressure_kpa=1.5,
                           contact_area_mm2=100.0)
    grip = GripResult(converged=True, grip_force_n=30.0, requested_grip_force_n=30.0, fingers={"index": finger},
                      pressure_map=PressureMap(theta_deg=[0.0, 90.0], y_mm=[0.0], pressure_kpa=[[1.0, 2.0]]),
                      pressure_sensor_diameter_mm=6.0, peak_log_strain={}, newton_iterations=3, load_steps=[],
                      convergence_criteria={}, contact_converged=True, augmentation_change_relative=0.0,
                      contact_penetration_um=1.0)
    return harmonic_result(HARMONIC).model_copy(update={"request": SimulationRequest.model_validate(request),
                                                        "grip": grip, "harmonic": None})


def finish(store: Store, job_id: str, result: SimulationResult, vtu: bytes = b"<VTKFile/>") -> None:
    """Do what a worker does on success: take the lease and write the outcome."""
    assert store.acquire(job_id, "test-worker", time.time(), 30.0) is not None
    assert store.complete(job_id, "test-worker", time.time(), result.model_dump_json(), {"model.vtu": vtu}) is not None


def post_raw(client: httpx.Client, body: str, path: str = "/v1/simulations") -> httpx.Response:
    return client.post(path, content=body.encode(), headers={"Content-Type": "application/json"})


def assert_problem(r: httpx.Response, status: int, slug: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["type"] == f"urn:havsim:problem:{slug}" and body["status"] == status and body["title"]
    return body


def job_ids(client: httpx.Client) -> list[str]:
    return [j["id"] for j in client.get("/v1/simulations", params={"limit": 100}).json()["items"]]


# ---- authentication and tenants -------------------------------------------------------------

def test_requests_without_a_valid_key_are_401(api: Api) -> None:
    r = api.anonymous.post("/v1/simulations", json=COARSE)
    assert_problem(r, 401, "unauthorized")
    assert r.headers["www-authenticate"] == "Bearer"
    assert_problem(api.anonymous.get("/v1/simulations", headers={"Authorization": "Bearer nope"}), 401, "unauthorized")
    assert_problem(api.anonymous.get("/v1/presets", headers={"Authorization": "Basic a2V5"}), 401, "unauthorized")
    assert api.anonymous.get("/healthz").json() == {"status": "ok"}
    assert api.anonymous.head("/healthz").status_code == 200  # a load balancer's HEAD probe
    assert api.store.list_jobs("", None, None, 10) == []


@pytest.mark.parametrize("path", ["/v1/simulations", "/v1/batches", "/v1/exposure"])
def test_a_caller_without_a_key_is_401_whatever_its_body(api: Api, path: str) -> None:
    """The key is checked before the body is read: a malformed body was a 422, a non-JSON one a 415."""
    for content, media in ((b'{"grip_force_n": 30,', "application/json"), (b"grip_force_n=30", "text/plain"),
                           (b'{"grip_force_n": -1}', "application/json")):
        for auth in ({}, {"Authorization": "Bearer nope"}):
            r = api.anonymous.post(path, content=content, headers={"Content-Type": media, **auth})
            assert_problem(r, 401, "unauthorized")
            assert r.headers["www-authenticate"] == "Bearer" and r.json()["instance"] == path
    assert job_ids(api.alice) == []


def test_another_tenants_job_is_a_404(api: Api) -> None:
    job_id = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    unknown = assert_problem(api.bob.get("/v1/simulations/00000000-0000-0000-0000-000000000000"), 404, "not-found")
    for method, path in (("GET", ""), ("GET", "/result"), ("GET", "/model.vtu"), ("DELETE", "")):
        body = assert_problem(api.bob.request(method, f"/v1/simulations/{job_id}{path}"), 404, "not-found")
        assert body["title"] == unknown["title"]
    assert job_ids(api.bob) == []
    assert api.alice.get(f"/v1/simulations/{job_id}").json()["status"] == "queued"  # bob's DELETE did nothing


# ---- validation: 4xx naming the field and the bound --------------------------------------------

SPECTRUM = {"frequencies_hz": [10.0, 20.0], "x_m_s2": [1.0, 2.0], "y_m_s2": [1.0, 2.0], "z_m_s2": [1.0, 2.0]}
INVALID = {
    "negative grip force": ({"grip_force_n": -5}, "grip_force_n", "greater_than", {"gt": 0.0}),
    "grip force above range": ({"grip_force_n": 500}, "grip_force_n", "less_than_equal", {"le": 200.0}),
    "missing grip force": ({"mesh": {"resolution": "coarse"}}, "grip_force_n", "missing", None),
    "unknown posture": ({"grip_force_n": 30, "posture": {"preset": "standing"}}, "posture.preset",
                        "literal_error", {"expected": "'iso10819'"}),
    "unknown mesh resolution": ({"grip_force_n": 30, "mesh": {"resolution": "ultra"}}, "mesh.resolution",
                                "literal_error", {"expected": "'coarse', 'default' or 'fine'"}),
    "sensor smaller than 1 mm": ({"grip_force_n": 30, "pressure_sensor_diameter_mm": 0.1},
                                 "pressure_sensor_diameter_mm", "greater_than_equal", {"ge": 1.0}),
    "10^6 frequencies": ({"grip_force_n": 30, "analyses": ["grip", "harmonic"],
                          "harmonic": {"frequencies_hz": list(range(1, 10**6 + 1))}},
                         "harmonic.frequencies_hz", "too_long", {"field_type": "List", "max_length": 2000,
                                                                 "actual_length": 10**6}),
    "frequencies not increasing": ({"grip_force_n": 30, "harmonic": {"frequencies_hz": [20.0, 10.0]}},
                                   "harmonic.frequencies_hz", "value_error", None),
    "spectrum axis length mismatch": ({"grip_force_n": 30, "harmonic": {"measured_spectrum": {**SPECTRUM,
                                                                                             "y_m_s2": [1.0]}}},
                                      "harmonic.measured_spectrum", "value_error", None),
    "spectrum above 1000 Hz": ({"grip_force_n": 30, "harmonic": {"measured_spectrum": {
        **SPECTRUM, "frequencies_hz": [10.0, 2000.0]}}}, "harmonic.measured_spectrum", "value_error", None),
    "spectrum missing an axis": ({"grip_force_n": 30, "harmonic": {"measured_spectrum": {
        k: v for k, v in SPECTRUM.items() if k != "z_m_s2"}}}, "harmonic.measured_spectrum.z_m_s2", "missing", None),
    "unknown parameter set": ({"grip_force_n": 30, "materials": {"parameter_set": "nope"}},
                              "materials.parameter_set", "value_error", None),
    "unknown override": ({"grip_force_n": 30, "materials": {"overrides": {"bogus_kpa": 1.0}}},
                         "materials.overrides", "value_error", None),
    "override below its bound": ({"grip_force_n": 30, "materials": {"overrides": {"hand_tissue_c10_kpa": -5}}},
                                 "materials.overrides.hand_tissue_c10_kpa", "greater_than_equal", {"ge": 0.01}),
    "override in the wrong unit (Pa for kPa)": ({"grip_force_n": 30, "materials": {"overrides": {
        "hand_tissue_c10_kpa": 1900}}}, "materials.overrides.hand_tissue_c10_kpa", "less_than_equal", {"le": 1000.0}),
    "override in the wrong unit (ms for s)": ({"grip_force_n": 30, "materials": {"overrides": {
        "arm_tissue_rayleigh_beta_s": 1.0}}}, "materials.overrides.arm_tissue_rayleigh_beta_s", "less_than_equal",
        {"le": 0.1}),
    "unknown output point": ({"grip_force_n": 30, "harmonic": {"output_points": ["elbow"]}},
                             "harmonic.output_points", "value_error", None),
    "no output points": ({"grip_force_n": 30, "harmonic": {"output_points": []}},
                         "harmonic.output_points", "value_error", None),
    "output point named twice": ({"grip_force_n": 30, "harmonic": {"output_points": ["wrist", "wrist"]}},
                                 "harmonic.output_points", "value_error", None),
    "spectrum outside the sweep": ({"grip_force_n": 30, "harmonic": {"measured_spectrum": {
        **SPECTRUM, "frequencies_hz": [20.0, 800.0]}}}, "harmonic.measured_spectrum", "value_error", None),
    "unknown field": ({"grip_force_n": 30, "grip_force_lbf": 7}, "grip_force_lbf", "extra_forbidden", None),
    "harmonic without grip": ({"grip_force_n": 30, "analyses": ["harmonic"]}, "analyses", "value_error", None),
    "harmonic settings without the analysis": ({"grip_force_n": 30, "harmonic": {"frequencies_hz": [10.0, 20.0]}},
                                               "harmonic", "value_error", None),
}


@pytest.mark.parametrize("case", list(INVALID), ids=list(INVALID))
def test_invalid_requests_name_the_field_and_bound(api: Api, case: str) -> None:
    body, field, error_type, bound = INVALID[case]
    before = job_ids(api.alice)
    problem = assert_problem(api.alice.post("/v1/simulations", json=body), 422, "validation-error")
    match = [e for e in problem["errors"] if e["field"] == field]
    assert match, problem["errors"]
    assert match[0]["error_type"] == error_type and match[0]["loc"][0] == "body"
    if bound is not None:
        assert match[0]["bound"] == bound
    assert field in problem["detail"]
    assert job_ids(api.alice) == before


@pytest.mark.parametrize("raw,field", [
    ('{"grip_force_n": NaN}', "grip_force_n"),
    ('{"grip_force_n": Infinity}', "grip_force_n"),
    ('{"grip_force_n": 30, "harmonic": {"frequencies_hz": [10, -Infinity]}}', "harmonic.frequencies_hz.1"),
    ('{"grip_force_n": 30, "materials": {"overrides": {"skin_e_mpa": NaN}}}', "materials.overrides.skin_e_mpa"),
])
def test_non_finite_numbers_are_422_never_stored(api: Api, raw: str, field: str) -> None:
    problem = assert_problem(post_raw(api.alice, raw), 422, "validation-error")
    assert [e["error_type"] for e in problem["errors"] if e["field"] == field] == ["finite_number"]
    assert job_ids(api.alice) == []


@pytest.mark.parametrize("raw,field", [
    ('{"grip_force_n": true}', "grip_force_n"),
    ('{"grip_force_n": "30"}', "grip_force_n"),
    ('{"grip_force_n": 30, "handle": {"diameter_mm": "45"}}', "handle.diameter_mm"),
    ('{"grip_force_n": 30, "materials": {"overrides": {"skin_e_mpa": true}}}', "materials.overrides.skin_e_mpa"),
    ('{"grip_force_n": 30, "harmonic": {"frequencies_hz": [10, "20"]}}', "harmonic.frequencies_hz.1"),
])
def test_a_number_given_as_another_type_is_422_not_coerced(api: Api, raw: str, field: str) -> None:
    """Lax validation ran ``true`` as 1 N and ``"30"`` as 30 N; an integer is still a number."""
    problem = assert_problem(post_raw(api.alice, raw), 422, "validation-error")
    assert field in [e["field"] for e in problem["errors"]]
    assert job_ids(api.alice) == []
    assert post_raw(api.alice, '{"grip_force_n": 30, "handle": {"diameter_mm": 45}}').status_code == 202


def test_a_body_that_is_not_json_is_415(api: Api) -> None:
    for path in ("/v1/simulations", "/v1/batches"):
        r = api.alice.post(path, content=b"grip_force_n=30", headers={"Content-Type": "application/x-www-form-urlencoded"})
        assert assert_problem(r, 415, "unsupported-media-type")["detail"].startswith("Content-Type")
    untyped = api.alice.post("/v1/simulations", content=json.dumps(COARSE).encode())
    assert "content-type" not in untyped.request.headers
    assert assert_problem(untyped, 415, "unsupported-media-type")["detail"].startswith("Content-Type ''")
    typed = api.alice.post("/v1/simulations", content=json.dumps(COARSE).encode(),
                           headers={"Content-Type": "application/json; charset=utf-8"})
    assert typed.status_code == 202 and job_ids(api.alice) == [typed.json()["id"]]


@pytest.mark.parametrize("body", [b'{"grip_force_n": 30,', b'{"grip_force_n": ' + b"1" * 5000 + b"}",
                                  b'{"grip_force_n": 30, "mesh": {"resolution": "co\xffarse"}}',
                                  b"[" * 100_000 + b"]" * 100_000],
                         ids=["malformed", "5000-digit-number", "not-utf-8", "deep-nesting"])
@pytest.mark.parametrize("path", ["/v1/simulations", "/v1/batches"])
def test_a_body_that_is_not_readable_json_is_422_on_the_body(api: Api, path: str, body: bytes) -> None:
    """Malformed JSON, and JSON that Python's reader refuses otherwise (FastAPI's 400), name the body."""
    r = api.alice.post(path, content=body, headers={"Content-Type": "application/json"})
    problem = assert_problem(r, 422, "validation-error")
    assert [(e["field"], e["error_type"]) for e in problem["errors"]] == [("body", "json_invalid")]


def test_body_over_the_size_limit_is_413(api: Api) -> None:
    limit = api.settings.max_body_bytes
    filler = json.dumps({"grip_force_n": 30, "pad": "x" * (limit + 10)})
    problem = assert_problem(post_raw(api.alice, filler), 413, "body-too-large")
    assert problem["errors"][0]["field"] == "body" and problem["errors"][0]["bound"] == {"max_bytes": limit}

    def chunks():  # no Content-Length: the limit is enforced while reading
        yield b'{"grip_force_n": 30, "pad": "'
        for _ in range(limit // 65536 + 2):
            yield b"x" * 65536
        yield b'"}'

    r = api.alice.post("/v1/simulations", content=chunks(), headers={"Content-Type": "application/json"})
    assert assert_problem(r, 413, "body-too-large")["errors"][0]["bound"] == {"max_bytes": limit}
    assert job_ids(api.alice) == []


def raw_post(api: Api, content_length: int, body: bytes, extra_headers: str = "") -> bytes:
    """POST over a bare socket (all of ``body`` written first), then everything the server sends.
    A failed write or a reset while reading raises, as it would for the client."""
    host, port = api.url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=30) as s:
        s.sendall((f"POST /v1/simulations HTTP/1.1\r\nHost: {host}\r\nAuthorization: Bearer {KEYS[0]}\r\n"
                   f"Content-Type: application/json\r\nContent-Length: {content_length}\r\n{extra_headers}\r\n"
                   ).encode() + body)
        received = b""
        while chunk := s.recv(1 << 16):
            received += chunk
    return received


def test_an_oversized_body_is_read_to_its_end_before_the_413(api: Api) -> None:
    """Closing with the body unread would reset the connection under the client's write."""
    limit = api.settings.max_body_bytes
    for size in (limit + 10, 2 * limit):
        assert raw_post(api, size, b"x" * size).startswith(b"HTTP/1.1 413 ")
    # no body is waited for when the declared size is beyond the drain, or the client awaits a 100
    assert raw_post(api, 2 * limit + 1, b"").startswith(b"HTTP/1.1 413 ")
    assert raw_post(api, limit + 10, b"", "Expect: 100-continue\r\n").startswith(b"HTTP/1.1 413 ")
    assert job_ids(api.alice) == []


# ---- nothing lost when a request fails ---------------------------------------------------------

def test_failed_requests_leave_stored_jobs_untouched(api: Api) -> None:
    kept = api.alice.post("/v1/simulations", json=COARSE, headers={"Idempotency-Key": "k1"}).json()
    for body, _, _, _ in list(INVALID.values())[:6]:
        api.alice.post("/v1/simulations", json=body, headers={"Idempotency-Key": "k1"})
    post_raw(api.alice, '{"grip_force_n": NaN}')
    bad_batch = api.alice.post("/v1/batches", json={"requests": [COARSE, {"grip_force_n": -1}, COARSE]})
    problem = assert_problem(bad_batch, 422, "validation-error")
    assert problem["errors"][0]["field"] == "requests.1.grip_force_n"
    assert_problem(api.alice.post("/v1/simulations", json={**COARSE, "grip_force_n": 31},
                                  headers={"Idempotency-Key": "k1"}), 409, "idempotency-key-reused")
    assert job_ids(api.alice) == [kept["id"]]
    now = api.alice.get(f"/v1/simulations/{kept['id']}").json()
    assert now["request"] == kept["request"] and now["status"] == "queued" and now["updated_at"] == kept["updated_at"]


# ---- idempotency and dedup -----------------------------------------------------------------------

def test_idempotency_key_returns_the_same_job(api: Api) -> None:
    first = api.alice.post("/v1/simulations", json=COARSE, headers={"Idempotency-Key": "abc"})
    again = api.alice.post("/v1/simulations", json=COARSE, headers={"Idempotency-Key": "abc"})
    assert first.status_code == 202 and again.status_code == 200
    assert again.json()["id"] == first.json()["id"] and again.headers["idempotent-replayed"] == "true"
    other = api.bob.post("/v1/simulations", json=COARSE, headers={"Idempotency-Key": "abc"})
    assert other.status_code == 202 and other.json()["id"] != first.json()["id"]  # keys are per tenant
    reused = api.alice.post("/v1/simulations", json={**COARSE, "grip_force_n": 40}, headers={"Idempotency-Key": "abc"})
    assert "different request body" in assert_problem(reused, 409, "idempotency-key-reused")["detail"]
    for bad_key in ("k" * 201, "ключ".encode()):  # too long; UTF-8 bytes that Starlette reads as latin-1
        bad = api.alice.post("/v1/simulations", json=COARSE, headers={"Idempotency-Key": bad_key})
        assert assert_problem(bad, 422, "validation-error")["errors"][0]["field"] == "Idempotency-Key"
    assert job_ids(api.alice) == [first.json()["id"]]


def test_identical_request_is_served_from_the_stored_result(api: Api) -> None:
    job_id = api.alice.post("/v1/simulations", json=HARMONIC).json()["id"]
    queued_twice = api.alice.post("/v1/simulations", json=HARMONIC)
    assert queued_twice.status_code == 202 and queued_twice.json()["id"] != job_id  # only results are reused
    finish(api.store, job_id, harmonic_result(HARMONIC))
    same = {**HARMONIC, "grip_force_n": 30.0, "handle": {"diameter_mm": 40}}  # same request once defaults apply
    r = api.alice.post("/v1/simulations", json=same)
    assert r.status_code == 200 and r.json()["id"] == job_id and r.json()["deduplicated"] is True
    assert r.json()["status"] == "succeeded" and r.headers["location"] == f"/v1/simulations/{job_id}"
    assert api.alice.get(f"/v1/simulations/{job_id}").json()["deduplicated"] is False
    assert api.alice.post("/v1/simulations", json={**HARMONIC, "grip_force_n": 31}).status_code == 202
    assert api.bob.post("/v1/simulations", json=HARMONIC).status_code == 202  # another tenant computes its own
    keyed = api.alice.post("/v1/simulations", json=HARMONIC, headers={"Idempotency-Key": "d1"})
    assert keyed.json()["id"] == job_id and keyed.json()["deduplicated"] is True
    replay = api.alice.post("/v1/simulations", json=HARMONIC, headers={"Idempotency-Key": "d1"})
    assert replay.json()["id"] == job_id and replay.headers["idempotent-replayed"] == "true"


# ---- results -----------------------------------------------------------------------------------

def test_result_endpoints(api: Api) -> None:
    job_id = api.alice.post("/v1/simulations", json=HARMONIC).json()["id"]
    not_yet = assert_problem(api.alice.get(f"/v1/simulations/{job_id}/result"), 409, "result-not-ready")
    assert not_yet["job_status"] == "queued"
    assert_problem(api.alice.get(f"/v1/simulations/{job_id}/transmissibility"), 409, "result-not-ready")
    result = harmonic_result(HARMONIC)
    vtu = b'<?xml version="1.0"?><VTKFile type="UnstructuredGrid">\x00\x01'
    finish(api.store, job_id, result, vtu)
    job = api.alice.get(f"/v1/simulations/{job_id}").json()
    assert job["status"] == "succeeded" and job["links"]["transmissibility"].endswith("/transmissibility")
    assert api.alice.get(job["links"]["result"]).json() == json.loads(result.model_dump_json())

    t = api.alice.get(f"/v1/simulations/{job_id}/transmissibility").json()
    assert t["frequencies_hz"] == FREQS
    assert t["points"]["wrist"]["x"] == pytest.approx([closed_form_t(f, 25.0) for f in FREQS])
    r = api.alice.get(f"/v1/simulations/{job_id}/transmissibility", headers={"Accept": "text/csv"})
    assert r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [float(row["frequency_hz"]) for row in rows] == FREQS
    assert [float(row["shoulder_z"]) for row in rows] == pytest.approx([closed_form_t(f, 30.0) / 4 for f in FREQS])
    assert set(rows[0]) == {"frequency_hz"} | {f"{p}_{a}" for p in ("wrist", "shoulder") for a in ("x", "y", "z", "rss")}
    for accept, served in (("application/json, text/csv;q=0", "application/json"), ("*/*", "application/json"),
                           ("text/csv;q=0.5, application/json;q=0.9", "application/json"),
                           ("text/*", "text/csv"), ("application/json;q=0.2, text/csv", "text/csv")):
        r = api.alice.get(f"/v1/simulations/{job_id}/transmissibility", headers={"Accept": accept})
        assert r.status_code == 200 and r.headers["content-type"].startswith(served), (accept, r.headers)
    assert_problem(api.alice.get(f"/v1/simulations/{job_id}/transmissibility", headers={"Accept": "image/png"}),
                   406, "not-acceptable")

    v = api.alice.get(f"/v1/simulations/{job_id}/model.vtu")
    assert v.content == vtu and "attachment" in v.headers["content-disposition"]
    assert_problem(api.alice.get(f"/v1/simulations/{job_id}/pressure-map"), 404, "not-computed")


# ---- listing -------------------------------------------------------------------------------------

def test_listing_is_newest_first_with_cursor_and_status_filter(api: Api) -> None:
    ids = [api.alice.post("/v1/simulations", json={**COARSE, "grip_force_n": 10 + i}).json()["id"] for i in range(5)]
    api.bob.post("/v1/simulations", json=COARSE)
    seen, cursor, pages = [], None, 0
    while True:
        page = api.alice.get("/v1/simulations", params={"limit": 2, **({"cursor": cursor} if cursor else {})}).json()
        seen += [j["id"] for j in page["items"]]
        pages += 1
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert seen == ids[::-1] and pages == 3
    for i in (1, 3):
        assert api.alice.delete(f"/v1/simulations/{ids[i]}").json()["status"] == "cancelled"
    cancelled = api.alice.get("/v1/simulations", params={"status": "cancelled"}).json()
    assert [j["id"] for j in cancelled["items"]] == [ids[3], ids[1]] and cancelled["next_cursor"] is None
    queued = api.alice.get("/v1/simulations", params={"status": "queued", "limit": 1}).json()
    rest = api.alice.get("/v1/simulations", params={"status": "queued", "cursor": queued["next_cursor"]}).json()
    assert [j["id"] for j in queued["items"] + rest["items"]] == [ids[4], ids[2], ids[0]]
    huge = base64.urlsafe_b64encode(b"seq:" + b"9" * 20).decode()        # well formed, beyond 64 bits
    bad = {"status": "done"}, {"cursor": "not-a-cursor"}, {"cursor": huge}, {"limit": 0}, {"limit": 101}
    fields = [assert_problem(api.alice.get("/v1/simulations", params=p), 422, "validation-error")["errors"][0]
              for p in bad]
    assert [f["field"] for f in fields] == ["status", "cursor", "cursor", "limit", "limit"]
    assert fields[3]["bound"] == {"ge": 1} and fields[4]["bound"] == {"le": 100}


def test_the_last_attempts_error_of_an_exhausted_job_is_a_problem_too(api: Api) -> None:
    job_id = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    assert api.store.acquire(job_id, "w", time.time() - 100.0, 1.0) is not None  # a lease long run out
    api.store.requeue_expired(job_id, time.time(), max_attempts=1)               # what the reaper does
    error = api.alice.get(f"/v1/simulations/{job_id}").json()["error"]
    assert error["type"] == "urn:havsim:problem:attempts-exhausted"
    assert error["last_error"]["type"] == "urn:havsim:problem:worker-lost" and error["last_error"]["title"]


# ---- cancel and delete ---------------------------------------------------------------------------

def test_a_stored_request_that_no_longer_validates_stays_readable_and_deletable(api: Api) -> None:
    """After an upgrade (a parameter set retired, a bound tightened) an old job's request may no
    longer validate: the job is still served as stored, listed, and cancelled by DELETE."""
    job = api.store.get(api.alice.post("/v1/simulations", json=COARSE).json()["id"])
    doc = {**job.request, "materials": {**job.request["materials"], "parameter_set": "retired_2025"}}
    old = job.model_copy(update={"id": str(uuid.uuid4()), "request": doc, "dedup_key": "retired"})
    api.store.insert([old])
    got = api.alice.get(f"/v1/simulations/{old.id}")
    assert got.status_code == 200 and got.json()["request"] == doc
    assert old.id in job_ids(api.alice)
    r = api.alice.delete(f"/v1/simulations/{old.id}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"


def test_links_name_only_the_results_that_were_computed(api: Api) -> None:
    grip_only = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    with_harmonic = api.alice.post("/v1/simulations", json=HARMONIC).json()["id"]
    finish(api.store, grip_only, harmonic_result(COARSE))
    finish(api.store, with_harmonic, harmonic_result(HARMONIC))
    links = {j: api.alice.get(f"/v1/simulations/{j}").json()["links"] for j in (grip_only, with_harmonic)}
    assert "transmissibility" not in links[grip_only] and {"result", "pressure_map", "model_vtu"} <= set(links[grip_only])
    assert links[with_harmonic]["transmissibility"] == f"/v1/simulations/{with_harmonic}/transmissibility"
    assert api.alice.get(links[with_harmonic]["transmissibility"]).status_code == 200


def test_delete_cancels_queued_flags_running_deletes_finished(api: Api) -> None:
    queued = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    r = api.alice.delete(f"/v1/simulations/{queued}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled" and r.json()["error"]["type"].endswith("cancelled")
    assert api.alice.delete(f"/v1/simulations/{queued}").status_code == 204
    assert_problem(api.alice.get(f"/v1/simulations/{queued}"), 404, "not-found")

    running = api.alice.post("/v1/simulations", json={**COARSE, "grip_force_n": 20}).json()["id"]
    assert api.store.acquire(running, "test-worker", time.time(), 30.0) is not None
    r = api.alice.delete(f"/v1/simulations/{running}")
    assert r.status_code == 202 and r.json()["status"] == "running" and r.json()["cancel_requested"] is True
    again = api.alice.delete(f"/v1/simulations/{running}")
    assert again.status_code == 200 and again.json()["status"] == "running"
    assert api.store.renew(running, "test-worker", time.time(), 30.0, "grip", 0.3).cancel_requested


# ---- batches -------------------------------------------------------------------------------------

def test_batch_sweep_is_reported_together(api: Api) -> None:
    sweep = [{**COARSE, "grip_force_n": f} for f in (10, 20, 30)]
    r = api.alice.post("/v1/batches", json={"requests": sweep}, headers={"Idempotency-Key": "sweep-1"})
    assert r.status_code == 202 and r.headers["location"] == f"/v1/batches/{r.json()['id']}"
    batch = r.json()
    assert batch["counts"]["queued"] == 3 and batch["status"] == "in_progress"
    assert [j["request"]["grip_force_n"] for j in batch["jobs"]] == [10.0, 20.0, 30.0]
    assert all(j["batch_id"] == batch["id"] for j in batch["jobs"])
    replay = api.alice.post("/v1/batches", json={"requests": sweep}, headers={"Idempotency-Key": "sweep-1"})
    assert replay.status_code == 200 and replay.json()["id"] == batch["id"]
    assert replay.headers["idempotent-replayed"] == "true"
    assert len(job_ids(api.alice)) == 3
    for j in batch["jobs"]:
        api.alice.delete(f"/v1/simulations/{j['id']}")
    done = api.alice.get(f"/v1/batches/{batch['id']}").json()
    assert done["status"] == "completed" and done["counts"]["cancelled"] == 3
    assert_problem(api.bob.get(f"/v1/batches/{batch['id']}"), 404, "not-found")
    too_many = api.alice.post("/v1/batches", json={"requests": [COARSE] * 101})
    assert assert_problem(too_many, 422, "validation-error")["errors"][0]["bound"]["max_length"] == 100
    empty = api.alice.post("/v1/batches", json={"requests": []})
    assert assert_problem(empty, 422, "validation-error")["errors"][0]["field"] == "requests"


def test_batch_reuses_stored_results(api: Api) -> None:
    job_id = api.alice.post("/v1/simulations", json=HARMONIC).json()["id"]
    finish(api.store, job_id, harmonic_result(HARMONIC))
    body = {"requests": [HARMONIC, {**HARMONIC, "grip_force_n": 50}]}
    batch = api.alice.post("/v1/batches", json=body, headers={"Idempotency-Key": "reuse-1"}).json()
    assert batch["jobs"][0]["id"] == job_id and batch["jobs"][0]["deduplicated"] is True
    assert batch["jobs"][1]["deduplicated"] is False
    replay = api.alice.post("/v1/batches", json=body, headers={"Idempotency-Key": "reuse-1"}).json()
    later = api.alice.get(f"/v1/batches/{batch['id']}").json()
    assert [j["deduplicated"] for j in replay["jobs"]] == [j["deduplicated"] for j in later["jobs"]] == [True, False]
    assert batch["counts"] == {"queued": 1, "running": 0, "succeeded": 1, "failed": 0, "cancelled": 0, "deleted": 0}


# ---- presets, probes, unknown routes -------------------------------------------------------------

def test_presets(api: Api) -> None:
    p = api.alice.get("/v1/presets").json()
    assert p["postures"] == ["iso10819"] and {"wang2022", "wu2017"} <= {s["name"] for s in p["parameter_sets"]}
    assert p["output_points"][0] == "shoulder" and len(p["output_points"]) == 8
    assert set(p["output_points"]) < set(p["landmarks"]) and "index_distal_dorsal" in p["landmarks"]
    assert p["mesh_resolutions"] == ["coarse", "default", "fine"] and p["max_frequencies"] == 2000


def test_parameter_set_serves_values_sources_and_the_ranges_validation_applies(api: Api) -> None:
    """``/v1/parameter-sets/{name}``: Table 2's values with units in their names, and the range of
    each parameter, which is the one a request's override is checked against."""
    p = api.alice.get("/v1/parameter-sets/wang2022").json()
    assert p["name"] == "wang2022" and p["parameters"]["hand_tissue_c10_kpa"] == 1.9 and p["sources"]
    assert p["ranges"]["skin_nu"] == {"ge": 0.0, "lt": 0.5} and set(p["ranges"]) == set(p["parameters"])
    for name, bounds in p["ranges"].items():
        value = p["parameters"][name]
        assert bounds.get("ge", -math.inf) <= value <= bounds.get("le", math.inf), name
        assert bounds.get("gt", -math.inf) < value < bounds.get("lt", math.inf), name
    top = p["ranges"]["skin_e_mpa"]["le"]
    for value, status in ((top, 202), (top * 1.001, 422)):
        body = {**COARSE, "materials": {"parameter_set": "wang2022", "overrides": {"skin_e_mpa": value}}}
        assert api.alice.post("/v1/simulations", json=body).status_code == status
    assert_problem(api.alice.get("/v1/parameter-sets/nope"), 404, "not-found")


def test_readyz_needs_a_live_worker(api: Api) -> None:
    body = assert_problem(api.anonymous.get("/readyz"), 503, "not-ready")
    assert body["checks"] == {"store": "ok", "broker": "ok"} and body["workers"] == 0
    api.store.beat("probe-worker", time.time())
    assert api.anonymous.get("/readyz").json() == {"status": "ready", "store": "ok", "broker": "ok", "workers": 1}
    api.store.beat("probe-worker", time.time() - 3600)
    assert api.anonymous.get("/readyz").status_code == 503


def test_unknown_routes_are_problems(api: Api) -> None:
    assert_problem(api.alice.get("/v1/nothing-here"), 404, "not-found")
    assert_problem(api.alice.put("/v1/simulations", json=COARSE), 405, "method-not-allowed")


# ---- exposure (ISO 5349-1, synchronous) ------------------------------------------------------------

ONE_BAND = {"name": "grinder", "duration_h": 2.0, "third_octave": {"band_centres_hz": [16.0], "x_m_s2": [3.0],
                                                                    "y_m_s2": [4.0], "z_m_s2": [12.0]}}


def test_exposure_json_and_csv(api: Api) -> None:
    r = api.alice.post("/v1/exposure", json={"tasks": [ONE_BAND]})
    assert r.status_code == 200, r.text
    result = r.json()
    task = result["tasks"][0]
    wh = task["bands"]["wh_factor"][0]
    assert task["a_hv_m_s2"] == pytest.approx(wh * 13.0, rel=1e-6)  # sqrt(3^2 + 4^2 + 12^2) = 13
    assert result["a8_m_s2"] == pytest.approx(task["a_hv_m_s2"] * (2.0 / 8.0) ** 0.5, rel=1e-9)
    c = api.alice.post("/v1/exposure", json={"tasks": [ONE_BAND]}, headers={"Accept": "text/csv"})
    rows = list(csv.DictReader(io.StringIO(c.text)))
    assert c.headers["content-type"].startswith("text/csv") and len(rows) == 1
    assert float(rows[0]["weighted_z_m_s2"]) == pytest.approx(12.0 * wh, rel=1e-5)
    bad = api.alice.post("/v1/exposure", json={"tasks": [{**ONE_BAND, "duration_h": -1}]})
    assert assert_problem(bad, 422, "validation-error")["errors"][0]["field"] == "tasks.0.duration_h"
    assert_problem(api.anonymous.post("/v1/exposure", json={"tasks": [ONE_BAND]}), 401, "unauthorized")


def test_unreachable_store_is_a_503_problem(tmp_path, start_api) -> None:
    from conftest import free_port, make_settings

    dead = make_settings("redis", tmp_path, redis_url=f"redis://127.0.0.1:{free_port()}/0")
    api = start_api(dead)
    body = assert_problem(api.anonymous.get("/readyz"), 503, "not-ready")
    assert body["checks"]["store"].startswith("unreachable") and body["checks"]["broker"].startswith("unreachable")
    r = api.alice.post("/v1/simulations", json=COARSE)
    assert_problem(r, 503, "store-unavailable")
    assert r.headers["retry-after"] == "5"


@pytest.fixture
def private_redis(tmp_path) -> Iterator[Callable[..., str]]:
    """Start a redis-server of the test's own (options as arguments); its URL."""
    from conftest import free_port

    servers: list[subprocess.Popen] = []

    def start(*options: str) -> str:
        port = free_port()
        servers.append(subprocess.Popen(["redis-server", "--port", str(port), "--save", "", "--appendonly", "no",
                                         "--dir", str(tmp_path), *options], stdout=subprocess.DEVNULL))
        client = redis.Redis(port=port)
        for _ in range(200):
            try:
                client.ping()
                break
            except redis.ConnectionError:
                time.sleep(0.05)
        client.close()
        return f"redis://127.0.0.1:{port}/0"

    yield start
    for server in servers:
        server.terminate()
        server.wait(timeout=10)


@pytest.mark.parametrize("options", [("--maxmemory", "100kb", "--maxmemory-policy", "noeviction"),
                                     ("--replicaof", "127.0.0.1", "1")], ids=["full", "read-only-replica"])
def test_a_store_refusing_writes_is_a_503_problem(options, tmp_path, start_api, private_redis) -> None:
    """A full Redis (OOM under docker-compose's noeviction) and a replica left read-only by a
    failover refuse writes: the store is unavailable (503, Retry-After), not the service broken."""
    from conftest import make_settings

    api = start_api(make_settings("redis", tmp_path, redis_url=private_redis(*options)))
    for r in (api.alice.post("/v1/simulations", json=COARSE), api.alice.post("/v1/batches", json={"requests": [COARSE]})):
        assert_problem(r, 503, "store-unavailable")
        assert r.headers["retry-after"] == "5"


def test_the_headers_clients_act_on_are_the_ones_the_spec_declares(api: Api) -> None:
    """Location and Idempotent-Replayed on submissions, WWW-Authenticate on 401: served, and
    declared in openapi.yaml for the status they come with."""
    spec = yaml.safe_load((Path(__file__).resolve().parents[1] / "openapi.yaml").read_text())["paths"]
    for path, body in (("/v1/simulations", COARSE), ("/v1/batches", {"requests": [COARSE]})):
        for r in (api.alice.post(path, json=body, headers={"Idempotency-Key": path}),
                  api.alice.post(path, json=body, headers={"Idempotency-Key": path})):
            declared = spec[path]["post"]["responses"][str(r.status_code)]["headers"]
            served = {"Location"} | ({"Idempotent-Replayed"} if r.headers.get("idempotent-replayed") else set())
            assert served <= set(declared) and all(h.lower() in r.headers for h in served), (path, r.status_code)
    r = api.anonymous.get("/v1/simulations")
    assert r.status_code == 401 and "WWW-Authenticate" in spec["/v1/simulations"]["get"]["responses"]["401"]["headers"]
    assert r.headers["www-authenticate"] == "Bearer"


def test_head_is_get_without_the_body_and_allow_names_every_method(api: Api) -> None:
    """HEAD was a 405 on every /v1 route (a FastAPI route takes only GET), OPTIONS too, and a
    405's Allow named one route's methods: GET on a job, which takes DELETE as well."""
    job_id = api.alice.post("/v1/simulations", json=HARMONIC).json()["id"]
    finish(api.store, job_id, harmonic_result(HARMONIC))
    for path in ("", "/result", "/transmissibility", "/model.vtu", "/pressure-map"):
        get, head = (api.alice.request(m, f"/v1/simulations/{job_id}{path}") for m in ("GET", "HEAD"))
        assert (head.status_code, head.content) == (get.status_code, b""), path
        assert {**head.headers, "date": ""} == {**get.headers, "date": ""}, path
    assert api.anonymous.head("/v1/presets").status_code == 401 and api.anonymous.head("/healthz").status_code == 200
    options = api.alice.options(f"/v1/simulations/{job_id}")
    assert options.status_code == 204 and options.headers["allow"] == "DELETE, GET, HEAD, OPTIONS"
    for method, path, allow in (("PUT", "/v1/simulations", "GET, HEAD, OPTIONS, POST"),
                                ("PATCH", f"/v1/simulations/{job_id}", "DELETE, GET, HEAD, OPTIONS"),
                                ("GET", "/v1/batches", "OPTIONS, POST")):
        r = api.alice.request(method, path)
        assert assert_problem(r, 405, "method-not-allowed")["detail"].endswith(allow) and r.headers["allow"] == allow
    assert api.alice.get(f"/v1/simulations/{job_id}").json()["status"] == "succeeded"


API_HEADERS = ("location", "idempotent-replayed", "content-disposition", "retry-after", "www-authenticate")
"""The response headers a client acts on: each one served must be declared for its status."""
STORELESS = ("/v1/presets", "/v1/parameter-sets/{name}", "/v1/exposure")


class Answers:
    """The API's responses by operation (lower-case method, route template), to hold against the spec."""

    def __init__(self) -> None:
        self.seen: dict[tuple[str, str], list[httpx.Response]] = {}

    def call(self, client: httpx.Client, method: str, route: str, path: str | None = None,
             **kw: Any) -> httpx.Response:
        r = client.request(method, path or route, **kw)
        self.seen.setdefault((method.lower(), route), []).append(r)
        return r


def answer_submissions(api: Api, answers: Answers) -> None:
    """POST /v1/simulations and /v1/batches into each of their statuses but 401 and 503."""
    key = {"Idempotency-Key": "spec"}
    for route, body, other in (("/v1/simulations", HARMONIC, COARSE),
                               ("/v1/batches", {"requests": [COARSE]}, {"requests": [HARMONIC]})):
        for kw in ({"json": body, "headers": key}, {"json": body, "headers": key}, {"json": other, "headers": key},
                   {"json": {**other, "pad": "x" * 30_000}}, {"json": {"grip_force_n": -1}},
                   {"content": b"{}", "headers": {"Content-Type": "text/plain"}}):
            answers.call(api.alice, "POST", route, **kw)


def answer_job_routes(api: Api, answers: Answers) -> None:
    """A job's routes for a grip-only and a harmonic result, a queued, a running and an unknown job."""
    bodies = [{**COARSE, "grip_force_n": 31}, HARMONIC, {**COARSE, "grip_force_n": 33}, {**COARSE, "grip_force_n": 34}]
    grip, harmonic, queued, running = (api.alice.post("/v1/simulations", json=b).json()["id"] for b in bodies)
    finish(api.store, grip, grip_result(bodies[0]))
    finish(api.store, harmonic, harmonic_result(HARMONIC))
    assert api.store.acquire(running, "w", time.time(), 30.0) is not None
    job, unknown = "/v1/simulations/{job_id}", str(uuid.uuid4())
    for suffix in ("", "/result", "/pressure-map", "/transmissibility", "/model.vtu"):
        for job_id in (grip, harmonic, queued, unknown):
            answers.call(api.alice, "GET", job + suffix, f"/v1/simulations/{job_id}{suffix}")
    for accept in ("text/csv", "image/png"):
        answers.call(api.alice, "GET", job + "/transmissibility", f"/v1/simulations/{harmonic}/transmissibility",
                     headers={"Accept": accept})
    for job_id in (queued, running, harmonic, unknown):
        answers.call(api.alice, "DELETE", job, f"/v1/simulations/{job_id}")


def answer_other_routes(api: Api, answers: Answers) -> None:
    """Listing, batches, presets, parameter sets and exposure, in each status but 401 and 503."""
    answers.call(api.alice, "GET", "/v1/simulations")
    answers.call(api.alice, "GET", "/v1/simulations", params={"limit": 0})
    batch = api.alice.post("/v1/batches", json={"requests": [COARSE]}).json()["id"]
    for batch_id in (batch, str(uuid.uuid4())):
        answers.call(api.alice, "GET", "/v1/batches/{batch_id}", f"/v1/batches/{batch_id}")
    answers.call(api.alice, "GET", "/v1/presets")
    for name in ("wang2022", "nope"):
        answers.call(api.alice, "GET", "/v1/parameter-sets/{name}", f"/v1/parameter-sets/{name}")
    exposure = {"tasks": [ONE_BAND]}
    for kw in ({"json": exposure}, {"json": exposure, "headers": {"Accept": "text/csv"}},
               {"json": exposure, "headers": {"Accept": "image/png"}}, {"json": {"tasks": []}},
               {"content": b"x" * 30_000, "headers": {"Content-Type": "text/csv"}},
               {"content": b"{}", "headers": {"Content-Type": "image/png"}}):
        answers.call(api.alice, "POST", "/v1/exposure", **kw)
    answers.call(api.anonymous, "GET", "/readyz")
    api.store.beat("spec-worker", time.time())
    answers.call(api.anonymous, "GET", "/readyz")
    answers.call(api.anonymous, "GET", "/healthz")


def answer_401_and_503(api: Api, dead: Api, answers: Answers) -> None:
    """Every /v1 operation called so far again without a key, and on a store that is down."""
    for (method, route), answered in list(answers.seen.items()):
        if not route.startswith("/v1/"):
            continue
        sent = answered[0].request
        answers.call(api.anonymous, method, route, sent.url.path, content=sent.content,
                     headers={k: v for k, v in sent.headers.items() if k == "content-type"})
        if route not in STORELESS:
            body = {"json": COARSE if route == "/v1/simulations" else {"requests": [COARSE]}} if method == "post" else {}
            answers.call(dead.alice, method, route, sent.url.path, **body)


def assert_declared(spec: dict[str, Any], method: str, route: str, r: httpx.Response) -> None:
    """The response's status is declared with its content type, headers and members."""
    declared = spec["paths"][route][method]["responses"][str(r.status_code)]
    media = r.headers.get("content-type", "").split(";")[0]
    assert media in declared.get("content", {}) or not (r.content or declared.get("content")), (r.status_code, media)
    assert {h for h in API_HEADERS if h in r.headers} <= {h.lower() for h in declared.get("headers", {})}, r.status_code
    schema = declared.get("content", {}).get(media, {}).get("schema", {})
    component = spec["components"]["schemas"].get(schema.get("$ref", "").rpartition("/")[2], {})
    if component and not component.get("additionalProperties"):
        assert set(component.get("required", [])) <= set(r.json()) <= set(component["properties"]), r.status_code


def test_the_spec_declares_what_each_route_answers_and_nothing_else(backend: str, tmp_path: Path,
                                                                   start_api: Callable[..., Api]) -> None:
    """Every status a route answers is declared with the content type, members and headers it
    is served with, and every declared status and content type is answered. The spec declared
    404 on submissions and listings, 422 where nothing is validated, 503 where the store is
    never read, JSON from /model.vtu, no shape for /transmissibility's JSON and no
    Content-Disposition."""
    spec = yaml.safe_load((Path(__file__).resolve().parents[1] / "openapi.yaml").read_text())
    api = start_api(make_settings(backend, tmp_path, max_body_bytes=20_000))
    dead = start_api(make_settings("redis", tmp_path / "dead", redis_url=f"redis://127.0.0.1:{free_port()}/0"))
    answers = Answers()
    for answer in (answer_submissions, answer_job_routes, answer_other_routes):
        answer(api, answers)
    answer_401_and_503(api, dead, answers)
    for route, operations in spec["paths"].items():
        for method, operation in operations.items():
            answered = answers.seen.get((method, route), [])
            assert {str(r.status_code) for r in answered} == set(operation["responses"]), (method, route)
            for r in answered:
                assert_declared(spec, method, route, r)
            for code, declared in operation["responses"].items():
                media = {r.headers.get("content-type", "").split(";")[0] for r in answered
                         if str(r.status_code) == code} - {""}
                assert set(declared.get("content", {})) == media, (method, route, code)
