"""Running one job: take the lease, run the solver, write the outcome once.

``run_job`` is what the Celery task calls with the job id. The lease is renewed two ways: by a
``LeaseKeeper`` thread every lease/3 seconds (a stage may go longer than a lease between progress
calls), and by every progress write. The progress callback also reads the cancel flag and stops
the solver cooperatively by raising ``solver.errors.Cancelled``. A progress write that fails on
an infrastructure error is logged and skipped, as the keeper skips a failed renewal: the keeper
still holds the lease, and the next write reads the cancel flag. Outcomes:

- a stored request that this version no longer accepts -> ``failed``, ``invalid-request``;
- solver error -> ``failed`` with the solver's problem object (never retried);
- soft time limit -> ``failed`` (a rerun would take as long);
- an infrastructure error (``TRANSIENT``: the store, the broker, the OS) -> the lease is released,
  the job requeued within the attempt budget and the caller retries with exponential backoff
  (``cancelled`` instead if its cancel was requested meanwhile);
- any other exception is a defect that a rerun would repeat -> ``failed`` with an
  ``internal-error`` problem naming the exception and the stage (never retried);
- lease lost (the reaper gave the job to another worker) -> nothing is written;
- the store failing to answer when the lease is taken -> the job stays queued and the caller
  retries after ``HAVSIM_RETRY_BACKOFF_S`` (the reaper would resend it only after
  ``HAVSIM_QUEUED_RESEND_S``).
"""

from __future__ import annotations

import logging
import os
import socket
import sqlite3
import threading
import time
import uuid
from typing import Any, NoReturn

import kombu.exceptions
import redis
from celery.exceptions import SoftTimeLimitExceeded
from pydantic import ValidationError

from solver.errors import Cancelled, SolverError
from worker.config import Settings
from worker.store import JobRecord, Store

log = logging.getLogger("havsim.worker")

TRANSIENT = (OSError, redis.exceptions.RedisError, sqlite3.OperationalError, kombu.exceptions.OperationalError)
"""Exceptions of the infrastructure (store, broker, operating system) that a retry may cure."""

PROGRESS_WRITE_S = 0.5
"""Minimum time between two progress writes within one stage."""


class LeaseKeeper(threading.Thread):
    """Renews a job's lease every ``lease_s / 3`` seconds until stopped or the lease is lost."""

    def __init__(self, store: Store, job_id: str, owner: str, lease_s: float) -> None:
        super().__init__(name=f"lease-{job_id}", daemon=True)
        self.store, self.job_id, self.owner, self.lease_s = store, job_id, owner, lease_s
        self.lost = threading.Event()
        self._stop_event = threading.Event()

    def run(self) -> None:
        while not self._stop_event.wait(self.lease_s / 3.0):
            try:
                renewed = self.store.renew(self.job_id, self.owner, time.time(), self.lease_s)
            except Exception:  # a store hiccup: keep trying until the lease itself runs out
                log.warning("lease renewal of %s failed; retrying", self.job_id, exc_info=True)
                continue
            if renewed is None:
                self.lost.set()
                return

    def stop(self) -> None:
        self._stop_event.set()
        self.join()


class ProgressReporter:
    """The ``progress(stage, fraction)`` callback handed to ``solver.pipeline.run``."""

    def __init__(self, store: Store, job_id: str, owner: str, lease_s: float, keeper: LeaseKeeper) -> None:
        self.store, self.job_id, self.owner, self.lease_s, self.keeper = store, job_id, owner, lease_s, keeper
        self.stage = "start"  # before the solver's first stage: its import, the request's validation
        self.lease_lost = False
        self._last_write = 0.0

    def __call__(self, stage: str, fraction: float) -> None:
        now = time.time()
        if stage == self.stage and now - self._last_write < PROGRESS_WRITE_S and fraction < 1.0:
            return
        self.stage, self._last_write = stage, now
        if self.keeper.lost.is_set():
            self._lost(stage)
        try:
            job = self.store.renew(self.job_id, self.owner, now, self.lease_s, stage,
                                   min(max(float(fraction), 0.0), 1.0))
        except TRANSIENT:  # a store hiccup: the keeper holds the lease, the next write tries again
            log.warning("progress write of %s (stage %s) failed; the run goes on", self.job_id, stage,
                        exc_info=True)
            return
        if job is None:
            self._lost(stage)
        if job.cancel_requested:
            raise Cancelled("cancelled at the caller's request", stage=stage)

    def _lost(self, stage: str) -> NoReturn:
        """Stop the run without writing anything: another worker owns the job now."""
        self.lease_lost = True
        raise Cancelled("the lease on this job was lost to another worker", stage=stage)


def worker_identity() -> str:
    """A lease owner token unique to this attempt."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:12]}"


def run_job(job_id: str, settings: Settings, store: Store) -> float | None:
    """Run a job to its end; returns a retry countdown (seconds) after an infrastructure error."""
    owner = worker_identity()
    try:
        job = store.acquire(job_id, owner, time.time(), settings.lease_s)
    except TRANSIENT:  # the job stays queued: without a retry only the reaper's resend would run it
        log.warning("job %s: the store did not answer when taking the lease; retrying in %g s", job_id,
                    settings.retry_backoff_s, exc_info=True)
        return settings.retry_backoff_s
    if job is None:
        log.info("job %s is not queued (duplicate delivery or cancelled); nothing to do", job_id)
        return None
    keeper = LeaseKeeper(store, job_id, owner, settings.lease_s)
    progress = ProgressReporter(store, job_id, owner, settings.lease_s, keeper)
    keeper.start()
    try:
        return _run_leased(job, owner, settings, store, progress)
    finally:
        keeper.stop()


class _StoredRequestInvalid(Exception):
    """The stored request does not validate under this version (an earlier one stored it)."""


def _solve(job: JobRecord, progress: ProgressReporter) -> tuple[str, dict[str, bytes]]:
    """The result document and artifacts of the job's request.

    The solver is imported here, in the pool process (the worker's main process stays free of
    it), so the first job of a process spends the import inside its time limits: a limit that
    fires there must end the job as any other attempt's end does, not leave it running."""
    from solver import pipeline
    from solver.request import SimulationRequest

    try:
        request = SimulationRequest.model_validate(job.request)
    except ValidationError as exc:
        raise _StoredRequestInvalid(str(exc)) from None
    outcome = pipeline.run(request, progress)
    return outcome.result.model_dump_json(), dict(outcome.artifacts)


def _run_leased(job: JobRecord, owner: str, settings: Settings, store: Store,
                progress: ProgressReporter) -> float | None:
    try:
        document, artifacts = _solve(job, progress)
        store.complete(job.id, owner, time.time(), document, artifacts)
    except _StoredRequestInvalid as exc:
        store.fail(job.id, owner, time.time(), _problem("invalid-request", "validate", str(exc)))
    except Cancelled as exc:
        if not progress.lease_lost:
            store.mark_cancelled(job.id, owner, time.time(), exc.stage)
    except SolverError as exc:
        store.fail(job.id, owner, time.time(), exc.to_dict())
    except SoftTimeLimitExceeded:
        store.fail(job.id, owner, time.time(), _problem(
            "time-limit-exceeded", progress.stage,
            f"the run exceeded the soft time limit of {settings.soft_time_limit_s:g} s"))
    except TRANSIENT as exc:
        log.exception("job %s: infrastructure error in stage %s", job.id, progress.stage)
        released = store.release(job.id, owner, time.time(), _problem(
            "internal-error", progress.stage, f"{type(exc).__name__}: {exc}"), settings.max_attempts)
        if released is not None and released.status == "queued":
            return settings.retry_backoff_s * 2.0 ** (job.attempts - 1)
    except Exception as exc:
        log.exception("job %s: unexpected error in stage %s", job.id, progress.stage)
        store.fail(job.id, owner, time.time(), _problem("internal-error", progress.stage,
                                                        f"{type(exc).__name__}: {exc}"))
    return None


def _problem(kind: str, stage: str, message: str) -> dict[str, Any]:
    return {"type": kind, "stage": stage, "message": message}
