"""The worker with real processes: real Celery workers on Redis and on the filesystem broker,
the API over HTTP, and real coarse simulations through ``solver.pipeline``."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import pytest

from conftest import COARSE, REPO, Api, WorkerProcess, make_settings, settings_env, wait_for
from solver.pipeline import STAGES
from worker.config import Settings
from worker.queue import enqueue, make_celery

FINISHED = ("succeeded", "failed", "cancelled")
JOB_TIMEOUT_S = 900.0
"""Longest wait for one coarse simulation on a loaded 2-core machine."""


def finished(job: dict[str, Any]) -> bool:
    return job["status"] in FINISHED


def running_in_a_stage(job: dict[str, Any]) -> bool:
    return job["status"] in FINISHED or (job["status"] == "running" and job["stage"] in STAGES)


@pytest.mark.slow
def test_coarse_simulation_end_to_end(backend: str, settings: Settings, api: Api,
                                      start_worker: Callable[..., WorkerProcess]) -> None:
    worker = start_worker(settings, api.store)
    ready = api.anonymous.get("/readyz")
    assert ready.status_code == 200 and ready.json()["workers"] >= 1
    r = api.alice.post("/v1/simulations", json=COARSE)
    assert r.status_code == 202 and r.headers["location"] == f"/v1/simulations/{r.json()['id']}"
    job_id = r.json()["id"]
    job = wait_for(api.alice, job_id, finished, timeout=JOB_TIMEOUT_S, why=worker.log)
    assert job["status"] == "succeeded", (job["error"], worker.log())
    assert job["attempts"] == 1 and job["fraction"] == 1.0 and job["error"] is None
    assert job["started_at"] <= job["finished_at"]

    result = api.alice.get(f"/v1/simulations/{job_id}/result").json()
    assert result["request"]["grip_force_n"] == 30.0
    assert result["provenance"]["mesh_resolution"] == "coarse" and result["harmonic"] is None
    assert result["grip"]["requested_grip_force_n"] == 30.0
    pm = api.alice.get(f"/v1/simulations/{job_id}/pressure-map").json()
    assert len(pm["pressure_kpa"]) == len(pm["y_mm"]) and len(pm["pressure_kpa"][0]) == len(pm["theta_deg"])
    assert pm == result["grip"]["pressure_map"]
    vtu = api.alice.get(f"/v1/simulations/{job_id}/model.vtu")
    assert vtu.status_code == 200 and b"VTKFile" in vtu.content[:400]
    t = api.alice.get(f"/v1/simulations/{job_id}/transmissibility")
    assert t.status_code == 404 and t.json()["type"].endswith("not-computed")
    assert api.bob.get(f"/v1/simulations/{job_id}/result").status_code == 404

    again = api.alice.post("/v1/simulations", json=COARSE)  # identical request: the stored result
    assert again.status_code == 200 and again.json()["id"] == job_id and again.json()["deduplicated"] is True

    enqueue(make_celery(settings), settings, job_id)  # a duplicate delivery of a finished job
    deadline = time.time() + 60
    while "is not queued" not in worker.log() and time.time() < deadline:
        time.sleep(0.5)
    assert "is not queued" in worker.log()
    assert api.alice.get(f"/v1/simulations/{job_id}").json()["attempts"] == 1


@pytest.mark.slow
def test_killed_worker_job_is_requeued_and_completes(tmp_path: Path, start_api: Callable[[Settings], Api],
                                                     start_worker: Callable[..., WorkerProcess]) -> None:
    """On the embedded back end, where the filesystem broker drops the message a dead worker had
    fetched: only the lease reaper brings the job back."""
    settings = make_settings("sqlite", tmp_path)
    api = start_api(settings)
    first = start_worker(settings, api.store, "doomed")
    job_id = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    job = wait_for(api.alice, job_id, running_in_a_stage, why=first.log)
    assert job["status"] == "running" and job["attempts"] == 1
    first.kill()
    second = start_worker(settings, api.store, "rescuer")
    job = wait_for(api.alice, job_id, finished, timeout=JOB_TIMEOUT_S, why=second.log)
    assert job["status"] == "succeeded", (job, second.log())
    assert job["attempts"] == 2
    assert api.alice.get(f"/v1/simulations/{job_id}/result").status_code == 200


@pytest.mark.slow
def test_cancel_of_a_running_job_stops_the_solver(tmp_path: Path, start_api: Callable[[Settings], Api],
                                                  start_worker: Callable[..., WorkerProcess]) -> None:
    settings = make_settings("sqlite", tmp_path)
    api = start_api(settings)
    worker = start_worker(settings, api.store)
    job_id = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    wait_for(api.alice, job_id, running_in_a_stage, why=worker.log)
    assert api.bob.delete(f"/v1/simulations/{job_id}").status_code == 404
    r = api.alice.delete(f"/v1/simulations/{job_id}")
    assert r.status_code in (202, 204) or r.json()["status"] == "cancelled"
    job = wait_for(api.alice, job_id, finished, timeout=300, why=worker.log)
    assert job["status"] == "cancelled", job
    assert job["error"]["type"].endswith(":cancelled") and job["error"]["stage"] in STAGES
    assert api.alice.get(f"/v1/simulations/{job_id}/result").status_code == 409
    assert api.alice.delete(f"/v1/simulations/{job_id}").status_code == 204
    assert api.alice.get(f"/v1/simulations/{job_id}").status_code == 404


@pytest.mark.slow
def test_soft_time_limit_fails_the_job_without_retry(tmp_path: Path, start_api: Callable[[Settings], Api],
                                                     start_worker: Callable[..., WorkerProcess]) -> None:
    settings = make_settings("sqlite", tmp_path, soft_time_limit_s=2.0, hard_time_limit_s=120.0)
    api = start_api(settings)
    worker = start_worker(settings, api.store)
    job_id = api.alice.post("/v1/simulations", json=COARSE).json()["id"]
    job = wait_for(api.alice, job_id, finished, timeout=240, why=worker.log)
    assert job["status"] == "failed" and job["attempts"] == 1, job
    assert job["error"]["type"].endswith(":time-limit-exceeded") and "2 s" in job["error"]["detail"]


def test_worker_refuses_a_visibility_timeout_not_above_the_hard_limit(tmp_path: Path) -> None:
    env = {**os.environ, **settings_env(make_settings("sqlite", tmp_path)), "HAVSIM_SOFT_TIME_LIMIT_S": "300",
           "HAVSIM_HARD_TIME_LIMIT_S": "600", "HAVSIM_VISIBILITY_TIMEOUT_S": "600", "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "api.cli", "worker"], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "HAVSIM_VISIBILITY_TIMEOUT_S (600.0) must exceed HAVSIM_HARD_TIME_LIMIT_S (600.0)" in proc.stderr


_FOURTH_RETRY = """
from celery.exceptions import Retry
from worker.celery_app import app
from worker.queue import TASK_NAME

task = app.tasks[TASK_NAME]
task.push_request(id="job-1", args=["job-1"], retries=3, called_directly=False)
try:
    task.retry(countdown=60)
except Retry:
    print("retried")
"""


def test_a_fourth_retry_is_sent(tmp_path: Path) -> None:
    """Celery's default limit of 3 retries made the 4th raise MaxRetriesExceededError: with
    HAVSIM_MAX_ATTEMPTS above 4, or a store that did not answer for a few deliveries when taking
    the lease, the message was dropped and the job sat queued until the reaper's resend."""
    settings = make_settings("sqlite", tmp_path, max_attempts=6)
    env = {**os.environ, **settings_env(settings), "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", _FOURTH_RETRY], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "retried", proc.stderr[-2000:]
    assert len(list((settings.broker_dir / "queue").glob("*.msg"))) == 1
