"""Time the exposure assessment of a one-minute, three-axis, 10 kHz time history, by stage and
through the whole HTTP path, for a JSON request and for the same samples as a CSV upload.

Stages: reading and validating the body (``request_from_json``: simdjson straight into arrays;
``csv_request``; and for comparison the plain ``ExposureRequest.model_validate_json``), the
arrays the assessment works on, the Wh filter, the FFT band analysis, ``assess`` as a whole and
the result's serialisation. HTTP: ``POST /v1/exposure`` through the real app (starlette's
TestClient: the ASGI app with its middleware, auth, routing and error handlers, in process;
the client's own cost is included, so this is an upper bound of the server's CPU), and with
``--uvicorn`` also through a ``havsim serve`` process over loopback (wall time at the client,
the server process's CPU time from /proc, in 10 ms ticks). Prints the median wall-clock and
CPU time of ``--repeat`` runs, the load average and the core count.
Run: ``.venv/bin/python bench/bench_exposure.py [--repeat N] [--uvicorn]``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from solver.exposure import ExposureRequest, assess, bands, weighting
from solver.exposure.assessment import _axes
from solver.exposure.csv_input import csv_request
from solver.exposure.json_input import request_from_json

FS_HZ = 10_000.0
SECONDS = 60.0
TASK = {"name": "grinding", "duration_h": 2.0}


def _signal() -> np.ndarray:
    """(3, n) grinder-like signal: 125 Hz tone with a harmonic, broadband noise, gravity on z,
    rounded to 1e-5 m/s^2 as a meter would print it."""
    rng = np.random.default_rng(0)
    t = np.arange(int(FS_HZ * SECONDS)) / FS_HZ
    axes = [a * np.sin(2 * np.pi * 125.0 * t + p) + 0.3 * a * np.sin(2 * np.pi * 250.0 * t)
            + rng.standard_normal(t.size) + g for a, p, g in ((8.0, 0.0, 0.0), (5.0, 1.0, 0.0),
                                                               (6.0, 2.0, 9.81))]
    return np.array(axes).round(5)


def _json_body(samples: np.ndarray) -> bytes:
    history = {"sampling_rate_hz": FS_HZ, **{f"{k}_m_s2": a.tolist() for k, a in zip("xyz", samples)}}
    return json.dumps({"tasks": [{**TASK, "time_history": history}]}).encode()


def _csv_body(samples: np.ndarray) -> bytes:
    """Meter-style export: time column in s (4 decimals: exact at 10 kHz), x, y, z."""
    out = io.BytesIO()
    t = np.arange(samples.shape[1]) / FS_HZ
    np.savetxt(out, np.column_stack([t, samples.T]), fmt=["%.4f", "%.5f", "%.5f", "%.5f"],
               delimiter=",", header="time [s],x [m/s^2],y [m/s^2],z [m/s^2]", comments="")
    return out.getvalue()


def _median(run: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall-clock and median CPU time of the process, s (the machine is shared: CPU
    time is what the code costs, wall time what a caller waits under the current load)."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        run()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def _stages(json_body: bytes, csv_body: bytes, repeat: int) -> list[tuple[str, tuple[float, float]]]:
    request = request_from_json(json_body)
    history = request.tasks[0].time_history
    samples = _axes(history)
    result = assess(request)
    return [
        ("JSON: ExposureRequest.model_validate_json", _median(
            lambda: ExposureRequest.model_validate_json(json_body), repeat)),
        ("JSON: request_from_json (parse+validate)", _median(lambda: request_from_json(json_body), repeat)),
        ("CSV: csv_request (parse+validate)", _median(
            lambda: csv_request(csv_body, **TASK), repeat)),
        ("arrays (3, n) for the assessment", _median(lambda: _axes(history), repeat)),
        ("Wh filter (sosfilt)", _median(lambda: weighting.wh_filter(samples, FS_HZ), repeat)),
        ("FFT band analysis", _median(lambda: bands.one_sided_power(samples, FS_HZ), repeat)),
        ("assess(request), all of it", _median(lambda: assess(request), repeat)),
        ("result.model_dump_json", _median(result.model_dump_json, repeat)),
    ]


def _http(json_body: bytes, csv_body: bytes, repeat: int) -> list[tuple[str, tuple[float, float]]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from starlette.testclient import TestClient
    from api.app import create_app
    from worker.config import Settings

    with tempfile.TemporaryDirectory(prefix="havsim-bench-") as tmp:
        app = create_app(Settings(data_dir=Path(tmp), api_keys=("bench",), max_body_bytes=64 << 20))
        with TestClient(app, headers={"Authorization": "Bearer bench"}) as client:
            def post(body: bytes, media: str, params: dict[str, object]) -> Callable[[], None]:
                def run() -> None:
                    response = client.post("/v1/exposure", content=body, params=params,
                                           headers={"Content-Type": media})
                    assert response.status_code == 200, response.text[:500]
                return run

            json_post, csv_post = post(json_body, "application/json", {}), post(csv_body, "text/csv", TASK)
            json_post(), csv_post()  # warm-up: imports, filter design (cached per sampling rate)
            figures = [("HTTP POST /v1/exposure, JSON", _median(json_post, repeat)),
                       ("HTTP POST /v1/exposure, CSV (text/csv)", _median(csv_post, repeat))]
        app.state.store.close()
    return figures


def _uvicorn(json_body: bytes, csv_body: bytes, repeat: int) -> list[tuple[str, tuple[float, float]]]:
    """Both uploads through a ``havsim serve`` subprocess: (client wall, server CPU) medians."""
    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory(prefix="havsim-bench-") as tmp:
        env = {**os.environ, "HAVSIM_DATA_DIR": tmp, "HAVSIM_API_KEYS": "bench",
               "HAVSIM_MAX_BODY_BYTES": str(64 << 20)}
        server = subprocess.Popen([sys.executable, "-m", "api.cli", "serve", "--port", str(port),
                                   "--log-level", "warning"], env=env, stdout=subprocess.DEVNULL)
        ticks = os.sysconf("SC_CLK_TCK")

        def server_cpu() -> float:
            fields = Path(f"/proc/{server.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / ticks

        try:
            client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120,
                                  headers={"Authorization": "Bearer bench"})
            deadline = time.time() + 60
            while True:
                try:
                    client.get("/healthz")
                    break
                except httpx.TransportError:
                    if time.time() > deadline or server.poll() is not None:
                        raise RuntimeError("havsim serve did not start") from None
                    time.sleep(0.2)
            figures = []
            for label, body, media, params in (("JSON", json_body, "application/json", {}),
                                               ("CSV (text/csv)", csv_body, "text/csv", TASK)):
                def post() -> None:
                    response = client.post("/v1/exposure", content=body, params=params,
                                           headers={"Content-Type": media})
                    assert response.status_code == 200, response.text[:500]
                post()
                wall, cpu = [], []
                for _ in range(repeat):
                    start, start_cpu = time.perf_counter(), server_cpu()
                    post()
                    wall.append(time.perf_counter() - start)
                    cpu.append(server_cpu() - start_cpu)
                figures.append((f"uvicorn POST /v1/exposure, {label} (server cpu)",
                                (statistics.median(wall), statistics.median(cpu))))
            client.close()
        finally:
            server.terminate()
            server.wait(timeout=30)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--uvicorn", action="store_true", help="also through a havsim serve process")
    args = parser.parse_args()
    repeat = args.repeat
    samples = _signal()
    json_body, csv_body = _json_body(samples), _csv_body(samples)
    assess(request_from_json(json_body))  # warm-up
    figures = _stages(json_body, csv_body, repeat) + _http(json_body, csv_body, repeat)
    if args.uvicorn:
        figures += _uvicorn(json_body, csv_body, repeat)
    print(f"one-minute 3-axis 10 kHz time history: JSON {len(json_body) / 1e6:.1f} MB, CSV "
          f"{len(csv_body) / 1e6:.1f} MB; median of {repeat}; {time.strftime('%Y-%m-%d %H:%M')}, "
          f"{platform.machine()}, {os.cpu_count()} cores, load average "
          f"{' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    for label, (wall, cpu) in figures:
        print(f"  {label:55s} wall {1e3 * wall:6.0f} ms   cpu {1e3 * cpu:6.0f} ms")


if __name__ == "__main__":
    main()
