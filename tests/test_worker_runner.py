"""The runner's lease keeping, progress and cooperative cancel against the real store (both back
ends), without running the solver."""

from __future__ import annotations

import importlib.abc
import logging
import sqlite3
import sys
import time
from types import SimpleNamespace
from typing import Any, Callable

import pytest
import redis
from celery.exceptions import SoftTimeLimitExceeded

import solver
import solver.pipeline
from solver.errors import Cancelled
from test_store import new_job
from worker.config import Settings
from worker.runner import LeaseKeeper, ProgressReporter, run_job
from worker.store import Store
from worker.store_redis import RedisStore


def leased(store: Store, lease_s: float) -> tuple[str, LeaseKeeper, ProgressReporter]:
    job = new_job()
    store.insert([job])
    assert store.acquire(job.id, "w", time.time(), lease_s) is not None
    keeper = LeaseKeeper(store, job.id, "w", lease_s)
    return job.id, keeper, ProgressReporter(store, job.id, "w", lease_s, keeper)


def test_progress_is_written_and_renews_the_lease(store: Store) -> None:
    job_id, _, report = leased(store, 5.0)
    t0 = time.time()
    report("mesh", 0.25)
    job = store.get(job_id)
    assert (job.stage, job.fraction) == ("mesh", 0.25) and job.lease_expires_at >= t0 + 5.0
    report("mesh", 0.5)  # within 0.5 s of the last write in the same stage: not written
    assert store.get(job_id).fraction == 0.25
    report("grip", 0.0)  # a new stage is always written
    assert store.get(job_id).stage == "grip"


def test_cancel_flag_stops_the_run_at_the_next_progress_call(store: Store) -> None:
    job_id, _, report = leased(store, 5.0)
    report("mesh", 0.1)
    store.cancel("t1", job_id, time.time())
    with pytest.raises(Cancelled) as info:
        report("grip", 0.3)
    assert info.value.stage == "grip" and not report.lease_lost


def test_a_lost_lease_stops_the_run_without_writing(store: Store) -> None:
    job_id, _, report = leased(store, 1.0)
    assert store.requeue_expired(job_id, time.time() + 2.0, max_attempts=3).status == "queued"
    with pytest.raises(Cancelled):
        report("grip", 0.5)
    assert report.lease_lost and store.get(job_id).stage is None


def test_lease_keeper_renews_until_the_lease_is_taken_away(store: Store) -> None:
    job_id, keeper, _ = leased(store, 1.2)
    first_expiry = store.get(job_id).lease_expires_at
    keeper.start()
    try:
        time.sleep(1.5)
        assert store.get(job_id).lease_expires_at > first_expiry + 0.3
        assert store.expired_leases(time.time()) == []
        store.requeue_expired(job_id, time.time() + 10.0, max_attempts=3)
        deadline = time.time() + 3.0
        while not keeper.lost.is_set() and time.time() < deadline:
            time.sleep(0.05)
        assert keeper.lost.is_set()
    finally:
        keeper.stop()


def test_run_job_ignores_a_job_that_is_not_queued(store: Store, settings: Settings) -> None:
    job = new_job()
    store.insert([job])
    store.cancel("t1", job.id, time.time())
    before = store.get(job.id)
    assert run_job(job.id, settings, store) is None
    assert store.get(job.id) == before
    assert run_job("no-such-job", settings, store) is None


def failing_renewals(monkeypatch: pytest.MonkeyPatch, store: Store, failing: set[int]) -> list[int]:
    """Make the ``failing`` calls (1-based) of ``store.renew`` raise the back end's own blip, as a
    Redis failover or an SQLite busy timeout does; returns the list of calls made so far."""
    calls: list[int] = []
    real = store.renew
    blip = (redis.exceptions.ConnectionError("Connection reset by peer") if isinstance(store, RedisStore)
            else sqlite3.OperationalError("database is locked"))

    def renew(*args: Any, **kwargs: Any) -> Any:
        calls.append(len(calls) + 1)
        if len(calls) in failing:
            raise blip
        return real(*args, **kwargs)

    monkeypatch.setattr(store, "renew", renew)
    return calls


def fake_pipeline(monkeypatch: pytest.MonkeyPatch, run: Callable[[Any, Any], Any]) -> None:
    """``solver.pipeline.run`` replaced: the runner's handling is under test, not the solver."""
    monkeypatch.setattr(solver.pipeline, "run", run)


def test_a_store_blip_when_the_lease_is_taken_retries_the_task(store: Store, settings: Settings,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """The task raised, Celery acked its message, and the job sat queued until the reaper's
    resend (``HAVSIM_QUEUED_RESEND_S``, 30 minutes by default)."""
    job = new_job()
    store.insert([job])

    def locked(*args: Any) -> None:
        raise sqlite3.OperationalError("database is locked")

    with monkeypatch.context() as blip:
        blip.setattr(store, "acquire", locked)
        assert run_job(job.id, settings, store) == settings.retry_backoff_s
    assert store.get(job.id).status == "queued"
    fake_pipeline(monkeypatch, lambda request, progress: SimpleNamespace(
        result=SimpleNamespace(model_dump_json=lambda: "{}"), artifacts={}))
    assert run_job(job.id, settings, store) is None
    assert (store.get(job.id).status, store.get(job.id).attempts) == ("succeeded", 1)


def test_a_failed_progress_write_does_not_stop_the_run(store: Store, monkeypatch: pytest.MonkeyPatch,
                                                         caplog: pytest.LogCaptureFixture) -> None:
    job_id, _, report = leased(store, 5.0)
    failing_renewals(monkeypatch, store, {1})
    with caplog.at_level(logging.WARNING, logger="havsim.worker"):
        report("mesh", 0.25)  # the write fails: logged, the run goes on
    assert "progress write" in caplog.text and not report.lease_lost
    assert store.get(job_id).status == "running" and store.get(job_id).stage is None
    report("grip", 0.5)  # the next write lands
    job = store.get(job_id)
    assert (job.status, job.stage, job.fraction) == ("running", "grip", 0.5)


def test_after_a_failed_progress_write_cancel_and_lost_lease_still_stop_the_run(
        store: Store, monkeypatch: pytest.MonkeyPatch) -> None:
    job_id, _, report = leased(store, 5.0)
    failing_renewals(monkeypatch, store, {1})
    report("mesh", 0.1)
    store.cancel("t1", job_id, time.time())
    with pytest.raises(Cancelled) as info:
        report("grip", 0.3)
    assert info.value.stage == "grip" and not report.lease_lost

    job_id, _, report = leased(store, 1.0)
    failing_renewals(monkeypatch, store, {1})
    report("mesh", 0.1)
    store.requeue_expired(job_id, time.time() + 2.0, max_attempts=3)
    with pytest.raises(Cancelled):
        report("grip", 0.5)
    assert report.lease_lost and store.get(job_id).status == "queued"


def test_run_job_survives_a_failed_progress_write(store: Store, settings: Settings,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """One blip in a progress write must not requeue a healthy run and spend an attempt."""
    job = new_job()
    store.insert([job])

    def run(request: Any, progress: Callable[[str, float], None]) -> Any:
        for stage in ("mesh", "grip", "post"):
            progress(stage, 0.0)
            progress(stage, 1.0)
        return SimpleNamespace(result=SimpleNamespace(model_dump_json=lambda: '{"ok": true}'), artifacts={})

    fake_pipeline(monkeypatch, run)
    calls = failing_renewals(monkeypatch, store, {3})
    assert run_job(job.id, settings, store) is None
    done = store.get(job.id)
    assert len(calls) >= 6 and (done.status, done.attempts) == ("succeeded", 1)
    assert store.result(job.id) == '{"ok": true}'


def test_run_job_ends_a_cancelled_job_that_hits_an_infrastructure_error(store: Store, settings: Settings,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """DELETE while running, then an OSError before the next progress call: cancelled, no retry."""
    job = new_job()
    store.insert([job])

    def run(request: Any, progress: Callable[[str, float], None]) -> Any:
        progress("mesh", 0.0)
        store.cancel("t1", job.id, time.time())
        raise OSError("gmsh: could not write /tmp/x.msh")

    fake_pipeline(monkeypatch, run)
    assert run_job(job.id, settings, store) is None  # no retry countdown
    done = store.get(job.id)
    assert (done.status, done.attempts, done.error["type"], done.error["stage"]) == ("cancelled", 1, "cancelled", "mesh")
    assert run_job(job.id, settings, store) is None and store.get(job.id) == done


def test_an_invalid_result_is_an_internal_error_not_an_invalid_request(store: Store, settings: Settings,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """A result document that fails its own validation (a NaN, say) is a defect of the run: an
    ``internal-error`` naming the stage, never "the stored request is no longer valid"."""
    from solver.result import PressureMap

    job = new_job()
    store.insert([job])

    def run(request: Any, progress: Callable[[str, float], None]) -> Any:
        progress("post", 0.0)
        return PressureMap(theta_deg=[0.0], y_mm=[0.0], pressure_kpa=[[float("nan")]])

    fake_pipeline(monkeypatch, run)
    assert run_job(job.id, settings, store) is None
    done = store.get(job.id)
    assert (done.status, done.error["type"], done.error["stage"]) == ("failed", "internal-error", "post")
    assert done.error["message"].startswith("ValidationError")


def test_a_stored_request_that_no_longer_validates_fails_as_invalid_request(store: Store, settings: Settings) -> None:
    job = new_job()
    store.insert([job.model_copy(update={"request": {**job.request, "grip_force_n": -1.0}})])
    assert run_job(job.id, settings, store) is None
    done = store.get(job.id)
    assert (done.status, done.error["type"], done.error["stage"]) == ("failed", "invalid-request", "validate")


class _ImportInterrupted(importlib.abc.MetaPathFinder):
    """An import of ``solver.pipeline`` that ``raising`` interrupts (a soft time limit, say)."""

    def __init__(self, raising: BaseException) -> None:
        self.raising = raising

    def find_spec(self, name: str, path: Any, target: Any = None) -> None:
        if name == "solver.pipeline":
            raise self.raising


@pytest.mark.parametrize("raising,kind", [(SoftTimeLimitExceeded(), "time-limit-exceeded"),
                                          (ImportError("libGLU.so.1: not found"), "internal-error")],
                         ids=["soft-time-limit", "import-error"])
def test_an_error_while_the_solver_is_imported_ends_the_attempt(store: Store, settings: Settings,
                                                                monkeypatch: pytest.MonkeyPatch,
                                                                raising: BaseException, kind: str) -> None:
    """A pool process imports the solver at its first job, inside the time limits. A soft limit
    that fired there (a 2 s limit on a loaded machine) escaped the runner: the job stayed
    running until its lease expired, then the reaper ran it again (attempt 2)."""
    job = new_job()
    store.insert([job])
    monkeypatch.delitem(sys.modules, "solver.pipeline")
    monkeypatch.delattr(solver, "pipeline")
    monkeypatch.setattr(sys, "meta_path", [_ImportInterrupted(raising), *sys.meta_path])
    assert run_job(job.id, settings, store) is None
    done = store.get(job.id)
    assert (done.status, done.attempts, done.error["type"], done.lease_owner) == ("failed", 1, kind, None)
    assert done.error["stage"] == "start"
