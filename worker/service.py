"""Job operations the API performs: submit (with idempotency and dedup), batches, cancel, delete.

Kept here rather than in ``api/`` so the rules about jobs live next to the store. The store is
written first and the broker second: a job the broker never got stays ``queued`` in the store,
and the reaper sends it again (``worker.reaper``), so an accepted job is never lost.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Literal, TypeVar

from solver import MODEL_VERSION, parameters
from solver.request import SimulationRequest
from worker.store import TERMINAL, BatchRecord, IdempotencyClaim, JobRecord, ReusedJobGone, Store, dedup_key

log = logging.getLogger("havsim.service")

DeleteOutcome = Literal["cancelled", "cancelling", "deleted", "unchanged"]
SUBMIT_TRIES = 3
"""How often a submission starts over after dropping a claim whose job was deleted, or after the
stored twin it was to reuse was deleted before its insert."""


class IdempotencyConflict(Exception):
    """An Idempotency-Key reused with a different request body."""


@dataclass(frozen=True)
class Submission:
    job: JobRecord
    created: bool
    replayed: bool = False
    deduplicated: bool = False


@dataclass(frozen=True)
class BatchSubmission:
    """A batch's jobs reused from earlier submissions keep their own ``batch_id``."""

    batch: BatchRecord
    created: bool


def _hash(doc: object) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def request_dedup_key(request: SimulationRequest, doc: dict[str, Any]) -> str:
    """The dedup key of a request (``doc`` is its JSON form): besides the request and the model
    version, the parameter set's name and version and the resolved parameter values, so a set
    recalibrated under the same name (new version, new values) never answers with an old result."""
    name = request.materials.parameter_set
    inputs = {"parameter_set": name, "parameter_set_version": parameters.load_set(name).version,
              "parameters": request.parameters().model_dump()}
    return dedup_key(doc, MODEL_VERSION, inputs)


T = TypeVar("T")


def _tried(attempt: Callable[[bool], T | None]) -> T | None:
    """``attempt(reuse)`` up to SUBMIT_TRIES times, until it answers: it starts over on None (a
    claim dropped) or ``ReusedJobGone``; the last try is told to reuse no stored twin."""
    for n in range(SUBMIT_TRIES):
        try:
            out = attempt(n < SUBMIT_TRIES - 1)
        except ReusedJobGone:
            continue
        if out is not None:
            return out
    return None


class JobService:
    def __init__(self, store: Store, send: Callable[[str], None]) -> None:
        self.store, self.send = store, send

    def _new_job(self, tenant: str, request: SimulationRequest, now: float, idem: str | None = None,
                 batch_id: str | None = None) -> JobRecord:
        doc = request.model_dump(mode="json")
        return JobRecord(id=str(uuid.uuid4()), tenant=tenant, request=doc, model_version=MODEL_VERSION,
                         dedup_key=request_dedup_key(request, doc), created_at=now, updated_at=now,
                         enqueued_at=now, idempotency_key=idem, batch_id=batch_id)

    def _send_all(self, job_ids: list[str]) -> None:
        for job_id in job_ids:
            try:
                self.send(job_id)
            except Exception:  # the job is in the store: the reaper resends it
                log.exception("could not hand job %s to the broker; the reaper will resend it", job_id)

    def _claim(self, tenant: str, scope: Literal["simulation", "batch"], key: str | None, target: str,
               body_hash: str, now: float) -> IdempotencyClaim | None:
        if key is None:
            return None
        return IdempotencyClaim(tenant=tenant, scope=scope, key=key, target=target, body_hash=body_hash,
                                created_at=now)

    @staticmethod
    def _check_replay(held: IdempotencyClaim, body_hash: str) -> str:
        if held.body_hash != body_hash:
            raise IdempotencyConflict(f"Idempotency-Key {held.key!r} was used with a different request body")
        return held.target

    def submit(self, tenant: str, request: SimulationRequest, idempotency_key: str | None = None) -> Submission:
        """A new queued job; the same job on a retry with the same key; a stored result if an
        identical request (same model version and parameters) already succeeded.

        A key whose job was deleted is dropped and the request submitted as new, and so is one
        whose stored twin is deleted before the key can point to it; the last try reuses nothing."""
        sub = _tried(lambda reuse: self._submit(tenant, request, idempotency_key, reuse))
        if sub is None:
            raise IdempotencyConflict("the job this Idempotency-Key created no longer exists")
        return sub

    def _submit(self, tenant: str, request: SimulationRequest, idempotency_key: str | None,
                reuse: bool) -> Submission | None:
        """One try of ``submit``; None if the key's claim pointed to a deleted job (now dropped)."""
        now = time.time()
        job = self._new_job(tenant, request, now, idempotency_key)
        body_hash = _hash(job.request)
        done_id = self.store.find_dedup(tenant, job.dedup_key) if reuse else None
        done = None if done_id is None else self.store.get_owned(tenant, done_id)
        if done is not None:
            claim = self._claim(tenant, "simulation", idempotency_key, done.id, body_hash, now)
            held = self.store.insert([], None, claim, reused=[done.id]) if claim is not None else None
            if held is None:
                return Submission(done, created=False, deduplicated=True)
            return self._replay(tenant, held, body_hash)
        held = self.store.insert([job], None, self._claim(tenant, "simulation", idempotency_key, job.id,
                                                          body_hash, now))
        if held is not None:
            return self._replay(tenant, held, body_hash)
        self._send_all([job.id])
        return Submission(job, created=True)

    def _replay(self, tenant: str, held: IdempotencyClaim, body_hash: str) -> Submission | None:
        """The job an earlier request with this key made; None, and the claim dropped, if that
        job was deleted (a claim outlives its job when it was made by a deduplicated request)."""
        job = self.store.get_owned(tenant, self._check_replay(held, body_hash))
        if job is None:
            self.store.drop_claim(held)
            return None
        return Submission(job, created=False, replayed=True, deduplicated=job.idempotency_key != held.key)

    def submit_batch(self, tenant: str, requests: list[SimulationRequest],
                     idempotency_key: str | None = None) -> BatchSubmission:
        """Many jobs and a batch record, written together; requests already computed reuse
        their stored results (looked for again if one of them is deleted before the write; the
        last try reuses nothing)."""
        sub = _tried(lambda reuse: self._submit_batch(tenant, requests, idempotency_key, reuse))
        assert sub is not None  # a try that reuses nothing has nothing to start over for
        return sub

    def _submit_batch(self, tenant: str, requests: list[SimulationRequest], idempotency_key: str | None,
                      reuse: bool) -> BatchSubmission:
        now = time.time()
        batch_id = str(uuid.uuid4())
        jobs = [self._new_job(tenant, r, now, batch_id=batch_id) for r in requests]
        body_hash = _hash([j.request for j in jobs])
        ids, new, reused = [], [], []
        for job in jobs:
            done_id = self.store.find_dedup(tenant, job.dedup_key) if reuse else None
            if done_id is not None:
                ids.append(done_id)
                reused.append(done_id)
            else:
                ids.append(job.id)
                new.append(job)
        batch = BatchRecord(id=batch_id, tenant=tenant, job_ids=ids, created_at=now)
        held = self.store.insert(new, batch, self._claim(tenant, "batch", idempotency_key, batch_id, body_hash, now),
                                 reused)
        if held is not None:
            existing = self.store.get_batch(self._check_replay(held, body_hash))
            if existing is None or existing.tenant != tenant:
                raise IdempotencyConflict("the batch this Idempotency-Key created no longer exists")
            return BatchSubmission(existing, created=False)
        self._send_all([j.id for j in new])
        return BatchSubmission(batch, created=True)

    def cancel_or_delete(self, tenant: str, job_id: str) -> tuple[DeleteOutcome, JobRecord] | None:
        """DELETE: cancel a queued job, flag a running one, delete a finished one; None if unknown.

        ``unchanged``: the job was already being cancelled, or finished before the flag was set.
        """
        job = self.store.get_owned(tenant, job_id)
        if job is None:
            return None
        if job.status in TERMINAL:
            return ("deleted", job) if self.store.delete(job_id) else None
        changed = self.store.cancel(tenant, job_id, time.time())
        if changed is not None:
            return ("cancelled" if changed.status == "cancelled" else "cancelling"), changed
        current = self.store.get_owned(tenant, job_id)
        return None if current is None else ("unchanged", current)
