"""The job store: the source of truth for jobs, results and artifacts (not Celery).

One small interface, two back ends (``worker.store_redis`` for production, ``worker.store_sqlite``
for the embedded default). A back end supplies atomic primitives; every state change of a job is
written here once, as a pure function of the current record applied by ``Store.update`` with a
compare-and-set (Redis WATCH/MULTI, SQLite ``UPDATE ... WHERE version = ?``), so two workers,
a reaper and the API never overwrite each other. Transitions::

    queued --acquire--> running --complete--> succeeded
       ^                  |  |----fail------> failed       (solver error, time limit, budget spent)
       |                  |  |----cancelled-> cancelled    (cooperative, flag set by the API)
       +---requeue/release+  (lease expired or infrastructure error, within the attempt budget)
    queued --cancel--> cancelled

A running job whose cancel was requested is never queued again: a release or an expired lease
ends it ``cancelled`` (``acquire`` refuses a queued job with the flag, so it would stay queued).

A running job holds a lease (an owner token and an expiry time); only the owner may renew it,
write progress or finish the job, so a duplicate delivery or a worker presumed dead does nothing.
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, Literal, Sequence

from pydantic import BaseModel, ConfigDict

from worker.config import Settings

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
JOB_STATUSES: tuple[str, ...] = ("queued", "running", "succeeded", "failed", "cancelled")
TERMINAL: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})
IDEMPOTENCY_TTL_S = 24 * 3600.0
"""How long an Idempotency-Key is remembered."""
WORKER_FORGET_S = 24 * 3600.0
"""Heartbeats older than this are dropped."""


class JobRecord(BaseModel):
    """One simulation job as stored; times are Unix seconds."""

    model_config = ConfigDict(extra="forbid")

    id: str
    tenant: str
    request: dict[str, Any]
    model_version: str
    dedup_key: str
    created_at: float
    updated_at: float
    enqueued_at: float
    status: JobStatus = "queued"
    seq: int = 0
    version: int = 0
    idempotency_key: str | None = None
    batch_id: str | None = None
    stage: str | None = None
    fraction: float | None = None
    attempts: int = 0
    cancel_requested: bool = False
    error: dict[str, Any] | None = None
    started_at: float | None = None
    attempt_started_at: float | None = None
    finished_at: float | None = None
    lease_owner: str | None = None
    lease_expires_at: float | None = None
    artifacts: list[str] = []


class BatchRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")

    id: str
    tenant: str
    job_ids: list[str]
    created_at: float


class IdempotencyClaim(BaseModel):
    """An Idempotency-Key taken by one request: what it created and a hash of its body."""

    model_config = ConfigDict(extra="forbid")

    tenant: str
    scope: Literal["simulation", "batch"]
    key: str
    target: str
    body_hash: str
    created_at: float


@dataclass(frozen=True)
class Completion:
    """What a succeeded job writes with its final record, in the same transaction."""

    document: str
    artifacts: dict[str, bytes]


Change = Callable[[JobRecord], JobRecord | None]
"""A transition: the new record, or None to leave the job as it is."""


def dedup_key(request: dict[str, Any], model_version: str, inputs: dict[str, Any]) -> str:
    """Hash of the canonical request JSON, the model version and ``inputs``, what else the result
    depends on (the service passes the parameter set's name, version and resolved values, which
    a recalibration changes under the same request): equal hashes, equal results."""
    parts = [model_version, _canonical(request), _canonical(inputs)]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _canonical(doc: Any) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)


class ReusedJobGone(Exception):
    """A stored job an insert was to point to (a deduplicated twin) was deleted before the insert;
    nothing was written, and the caller looks for twins again."""


class Store(ABC):
    """Jobs, results, artifacts, batches, idempotency keys and worker heartbeats."""

    # ---- back-end primitives -------------------------------------------------------------
    @abstractmethod
    def ping(self) -> None:
        """Raise if the store cannot be reached."""

    @abstractmethod
    def insert(self, jobs: list[JobRecord], batch: BatchRecord | None = None,
               claim: IdempotencyClaim | None = None, reused: Sequence[str] = ()) -> IdempotencyClaim | None:
        """Write new jobs (assigning ``seq``), a batch and an idempotency claim, all or nothing.

        If ``claim``'s key is already held (and not expired), write nothing and return the holder.
        ``reused`` are the ids of stored jobs the batch or claim points to (deduplicated twins):
        if one of them has been deleted meanwhile, write nothing and raise ``ReusedJobGone``.
        """

    @abstractmethod
    def drop_claim(self, claim: IdempotencyClaim) -> bool:
        """Remove ``claim`` if it is still the one held for its key (a newer holder is kept)."""

    @abstractmethod
    def get(self, job_id: str) -> JobRecord | None:
        """The job of any tenant (the worker's view)."""

    @abstractmethod
    def _cas(self, job_id: str, change: Change, completion: Completion | None) -> JobRecord | None:
        """Apply ``change`` atomically against the current version (retrying on a race)."""

    @abstractmethod
    def list_jobs(self, tenant: str, status: str | None, before_seq: int | None,
                  limit: int) -> list[JobRecord]:
        """A tenant's jobs with ``seq < before_seq``, newest first, at most ``limit``."""

    @abstractmethod
    def find_dedup(self, tenant: str, key: str) -> str | None:
        """Id of a succeeded job of this tenant whose request has this dedup key."""

    @abstractmethod
    def expired_leases(self, now: float) -> list[str]:
        """Ids of running jobs whose lease ran out before ``now``."""

    @abstractmethod
    def stale_queued(self, before: float) -> list[str]:
        """Ids of queued jobs last handed to the broker before ``before``."""

    @abstractmethod
    def delete(self, job_id: str) -> bool:
        """Remove a finished job with its result, artifacts and dedup entry, and the claim of its
        Idempotency-Key if that still points to it (a key reused after its expiry points to a
        newer job, whose retries must keep finding it)."""

    @abstractmethod
    def result(self, job_id: str) -> str | None:
        """The result document (JSON text) of a succeeded job."""

    @abstractmethod
    def artifact(self, job_id: str, name: str) -> bytes | None:
        ...

    @abstractmethod
    def get_batch(self, batch_id: str) -> BatchRecord | None:
        ...

    @abstractmethod
    def beat(self, worker_id: str, now: float) -> None:
        """Record that a worker is alive."""

    @abstractmethod
    def live_workers(self, since: float) -> int:
        """How many workers beat at or after ``since``."""

    @abstractmethod
    def close(self) -> None:
        ...

    # ---- transitions, the same for every back end ----------------------------------------
    def update(self, job_id: str, change: Change, completion: Completion | None = None) -> JobRecord | None:
        """Apply one transition; returns the written record, or None if nothing changed."""

        def versioned(old: JobRecord) -> JobRecord | None:
            new = change(old)
            return None if new is None else new.model_copy(update={"version": old.version + 1})

        return self._cas(job_id, versioned, completion)

    def get_owned(self, tenant: str, job_id: str) -> JobRecord | None:
        """The job if it belongs to ``tenant``; another tenant's job is indistinguishable from none."""
        job = self.get(job_id)
        return job if job is not None and job.tenant == tenant else None

    def acquire(self, job_id: str, owner: str, now: float, lease_s: float) -> JobRecord | None:
        """Take the lease of a queued job; None if it is not queued (duplicate delivery).

        A queued job with its cancel flag set (requeued so before releases honoured the flag)
        is ended ``cancelled`` instead, so the reaper's resend finishes it."""

        def change(j: JobRecord) -> JobRecord | None:
            if j.status != "queued":
                return None
            if j.cancel_requested:
                return j.model_copy(update=_cancelled(now, "queued"))
            return j.model_copy(update={
                "status": "running", "attempts": j.attempts + 1, "lease_owner": owner,
                "lease_expires_at": now + lease_s, "started_at": j.started_at or now, "attempt_started_at": now,
                "stage": None, "fraction": 0.0, "updated_at": now})

        job = self.update(job_id, change)
        return job if job is not None and job.status == "running" else None

    def renew(self, job_id: str, owner: str, now: float, lease_s: float,
              stage: str | None = None, fraction: float | None = None) -> JobRecord | None:
        """Extend the lease (and write progress); None if the lease is no longer ours."""

        def change(j: JobRecord) -> JobRecord | None:
            if not _owns(j, owner):
                return None
            progress = {} if stage is None else {"stage": stage, "fraction": fraction}
            return j.model_copy(update={"lease_expires_at": now + lease_s, "updated_at": now, **progress})

        return self.update(job_id, change)

    def complete(self, job_id: str, owner: str, now: float, document: str,
                 artifacts: dict[str, bytes]) -> JobRecord | None:
        """Write the result once, with the job's final state, in one transaction."""

        def change(j: JobRecord) -> JobRecord | None:
            if not _owns(j, owner):
                return None
            return j.model_copy(update={**_finished(now), "status": "succeeded", "stage": None,
                                        "fraction": 1.0, "artifacts": sorted(artifacts)})

        return self.update(job_id, change, Completion(document, artifacts))

    def fail(self, job_id: str, owner: str, now: float, problem: dict[str, Any]) -> JobRecord | None:
        """End a running job as failed with a problem object (never retried)."""

        def change(j: JobRecord) -> JobRecord | None:
            if not _owns(j, owner):
                return None
            return j.model_copy(update={**_finished(now), "status": "failed", "error": problem})

        return self.update(job_id, change)

    def mark_cancelled(self, job_id: str, owner: str, now: float, stage: str) -> JobRecord | None:
        """The worker stopped a running job whose cancel flag was set."""

        def change(j: JobRecord) -> JobRecord | None:
            if not _owns(j, owner):
                return None
            return j.model_copy(update=_cancelled(now, stage))

        return self.update(job_id, change)

    def release(self, job_id: str, owner: str, now: float, problem: dict[str, Any],
                max_attempts: int) -> JobRecord | None:
        """Give a job back after an infrastructure error: queued again, failed when the attempt
        budget is spent, cancelled when the caller asked for it meanwhile."""

        def change(j: JobRecord) -> JobRecord | None:
            return _requeue_or_fail(j, now, problem, max_attempts) if _owns(j, owner) else None

        return self.update(job_id, change)

    def requeue_expired(self, job_id: str, now: float, max_attempts: int,
                        time_limit_s: float | None = None) -> JobRecord | None:
        """The reaper's transition: a running job whose lease expired (its worker died). An
        attempt that had run ``time_limit_s`` (the hard limit, at which Celery kills the process
        that ignored the soft one) fails ``time-limit-exceeded``: a rerun would take as long.

        How long an attempt ran is measured to its lease's expiry, not to ``now``: its worker
        renewed the lease while alive, and a job whose workers were all down for longer than
        the limit was not running all that time (one killed less than a lease before the limit
        counts as having reached it)."""

        def change(j: JobRecord) -> JobRecord | None:
            if j.status != "running" or (j.lease_expires_at or 0.0) >= now:
                return None
            ran = (j.lease_expires_at or now) - (j.attempt_started_at or now)
            if time_limit_s is not None and ran >= time_limit_s and not j.cancel_requested:
                return j.model_copy(update={**_finished(now), "status": "failed", "error": {
                    "type": "time-limit-exceeded", "stage": j.stage or "unknown",
                    "message": f"attempt {j.attempts} held its lease for {ran:.0f} s, past the hard time "
                               f"limit of {time_limit_s:g} s, and was stopped"}})
            lost = {"type": "worker-lost", "stage": j.stage or "unknown",
                    "message": f"the worker running attempt {j.attempts} stopped renewing its lease"}
            return _requeue_or_fail(j, now, lost, max_attempts)

        return self.update(job_id, change)

    def mark_resent(self, job_id: str, now: float, before: float) -> JobRecord | None:
        """A queued job whose message may have been lost is handed to the broker again."""

        def change(j: JobRecord) -> JobRecord | None:
            if j.status != "queued" or j.enqueued_at >= before:
                return None
            return j.model_copy(update={"enqueued_at": now, "updated_at": now})

        return self.update(job_id, change)

    def cancel(self, tenant: str, job_id: str, now: float) -> JobRecord | None:
        """Cancel a queued job at once, or flag a running one for the worker; None otherwise."""

        def change(j: JobRecord) -> JobRecord | None:
            if j.tenant != tenant:
                return None
            if j.status == "queued":
                return j.model_copy(update={**_cancelled(now, "queued"), "cancel_requested": True})
            if j.status == "running" and not j.cancel_requested:
                return j.model_copy(update={"cancel_requested": True, "updated_at": now})
            return None

        return self.update(job_id, change)


def _owns(job: JobRecord, owner: str) -> bool:
    return job.status == "running" and job.lease_owner == owner


def _finished(now: float) -> dict[str, Any]:
    return {"finished_at": now, "updated_at": now, "lease_owner": None, "lease_expires_at": None}


def _cancel_problem(stage: str) -> dict[str, Any]:
    return {"type": "cancelled", "stage": stage, "message": "cancelled at the caller's request"}


def _cancelled(now: float, stage: str) -> dict[str, Any]:
    """The update that ends a job as cancelled in ``stage``."""
    return {**_finished(now), "status": "cancelled", "error": _cancel_problem(stage)}


def _requeue_or_fail(job: JobRecord, now: float, problem: dict[str, Any], max_attempts: int) -> JobRecord:
    """A running job given back (``problem`` says why): cancelled if its cancel was requested,
    since a queued job with the flag is never acquired; else queued again, or failed when the
    attempt budget is spent."""
    if job.cancel_requested:
        return job.model_copy(update=_cancelled(now, problem.get("stage") or job.stage or "unknown"))
    if job.attempts >= max_attempts:
        spent = {"type": "attempts-exhausted", "stage": problem.get("stage", "unknown"),
                 "message": f"gave up after {job.attempts} attempt(s); last: {problem.get('message')}",
                 "last_error": problem}
        return job.model_copy(update={**_finished(now), "status": "failed", "error": spent})
    return job.model_copy(update={"status": "queued", "lease_owner": None, "lease_expires_at": None,
                                  "stage": None, "fraction": None, "enqueued_at": now, "updated_at": now})


def open_store(settings: Settings) -> Store:
    """The back end the settings choose: Redis when a URL is set, else SQLite in the data dir."""
    if settings.embedded:
        from worker.store_sqlite import SqliteStore
        return SqliteStore(settings.sqlite_path)
    from worker.store_redis import RedisStore
    return RedisStore(settings.redis_url or "", settings.key_prefix)
