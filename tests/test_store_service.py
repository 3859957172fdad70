"""The job service's rules over the store (dedup and Idempotency-Keys), on both back ends, without
the HTTP layer: what ``POST /v1/simulations`` answers comes from ``JobService.submit``."""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

import solver.parameters as P
from solver import MODEL_VERSION
from solver.request import SimulationRequest
from worker.service import IdempotencyConflict, JobService
from worker.store import BatchRecord, IdempotencyClaim, JobRecord, ReusedJobGone, Store

REQ = {"grip_force_n": 30.0, "mesh": {"resolution": "coarse"}, "analyses": ["grip"],
       "materials": {"parameter_set": "wu2017"}}


def request(**changes: Any) -> SimulationRequest:
    return SimulationRequest.model_validate({**REQ, **changes})


def finish(store: Store, job_id: str) -> None:
    """What a worker does on success."""
    assert store.acquire(job_id, "w", time.time(), 30.0) is not None
    assert store.complete(job_id, "w", time.time(), '{"done": true}', {}) is not None


@pytest.fixture
def service(store: Store) -> JobService:
    return JobService(store, lambda job_id: None)


@pytest.fixture
def parameter_sets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A private copy of the shipped parameter sets, which a test may recalibrate."""
    sets = tmp_path / "parameter_sets"
    shutil.copytree(P.PARAMETER_SET_DIR, sets)
    monkeypatch.setattr(P, "PARAMETER_SET_DIR", sets)
    P.load_set.cache_clear()
    yield sets
    P.load_set.cache_clear()


def recalibrate(sets: Path, name: str, new_version: bool, new_values: bool) -> None:
    """Rewrite a set as ``havsim calibrate`` does: same name, a new version and/or new values."""
    path = sets / f"{name}.json"
    doc = json.loads(path.read_text())
    if new_version:
        doc["version"] += "-refit"
    if new_values:
        doc["parameters"]["hand_tissue_c10_kpa"] *= 2.0
    path.write_text(json.dumps(doc))
    P.load_set.cache_clear()


# ---- dedup ------------------------------------------------------------------------------------

@pytest.mark.parametrize("new_version,new_values", [(True, True), (True, False), (False, True)],
                         ids=["version-and-values", "version-only", "values-only"])
def test_a_recalibrated_set_does_not_dedup_onto_the_old_result(service: JobService, store: Store,
                                                                 parameter_sets: Path, new_version: bool,
                                                                 new_values: bool) -> None:
    first = service.submit("t1", request()).job
    finish(store, first.id)
    assert service.submit("t1", request()).deduplicated  # the same set: the stored result
    recalibrate(parameter_sets, "wu2017", new_version, new_values)
    again = service.submit("t1", request())
    assert again.created and not again.deduplicated and again.job.id != first.id
    finish(store, again.job.id)
    third = service.submit("t1", request())
    assert third.deduplicated and third.job.id == again.job.id


def test_jobs_stored_under_the_old_key_are_kept_and_no_longer_matched(service: JobService,
                                                                      store: Store) -> None:
    """A job written before the key included the parameters: readable, listed and deletable as
    before; an identical request now runs anew (its old key matches nothing)."""
    doc = request().model_dump(mode="json")
    now = time.time()
    before = json.dumps(doc, sort_keys=True, separators=(",", ":"))     # the key's formula until 2026-12-21
    old = JobRecord(id="old-" + str(now), tenant="t1", request=doc, model_version=MODEL_VERSION,
                    dedup_key=hashlib.sha256(f"{MODEL_VERSION}\n{before}".encode()).hexdigest(),
                    created_at=now, updated_at=now, enqueued_at=now)
    store.insert([old])
    finish(store, old.id)
    assert store.find_dedup("t1", old.dedup_key) == old.id
    new = service.submit("t1", request())
    assert new.created and not new.deduplicated and new.job.dedup_key != old.dedup_key
    assert store.get_owned("t1", old.id).status == "succeeded" and store.result(old.id) == '{"done": true}'
    assert [j.id for j in store.list_jobs("t1", None, None, 10)] == [new.job.id, old.id]
    assert service.cancel_or_delete("t1", old.id)[0] == "deleted"
    assert store.find_dedup("t1", old.dedup_key) is None and store.get(new.job.id) is not None


# ---- Idempotency-Keys -------------------------------------------------------------------------

def test_a_key_whose_job_was_deleted_submits_anew(service: JobService, store: Store) -> None:
    """The key's claim outlives its job when a deduplicated request took it: a retry of the same
    body is a new submission (202), not a 409 for 24 hours."""
    first = service.submit("t1", request(), "create-1").job
    finish(store, first.id)
    dedup = service.submit("t1", request(), "dedup-1")
    assert dedup.deduplicated and dedup.job.id == first.id
    assert service.cancel_or_delete("t1", first.id)[0] == "deleted"
    for key in ("dedup-1", "create-1"):
        again = service.submit("t1", request(), key)
        assert again.created and not again.replayed and again.job.id != first.id
        replay = service.submit("t1", request(), key)
        assert replay.replayed and replay.job.id == again.job.id
    assert len(store.list_jobs("t1", "queued", None, 10)) == 2


def test_a_key_whose_job_was_deleted_still_refuses_another_body(service: JobService, store: Store) -> None:
    first = service.submit("t1", request(), "create-1").job
    finish(store, first.id)
    service.submit("t1", request(), "dedup-1")
    service.cancel_or_delete("t1", first.id)
    with pytest.raises(IdempotencyConflict):
        service.submit("t1", request(grip_force_n=40.0), "dedup-1")
    assert store.list_jobs("t1", None, None, 10) == []


def test_a_replay_of_a_deduplicated_submission_says_so_again(service: JobService, store: Store) -> None:
    first = service.submit("t1", request(), "create-1").job
    finish(store, first.id)
    answers = [service.submit("t1", request(), "dedup-1") for _ in range(2)]
    assert [(a.deduplicated, a.replayed) for a in answers] == [(True, False), (True, True)]
    assert not service.submit("t1", request(), "create-1").deduplicated


# ---- a twin deleted while it is being reused -------------------------------------------------

def _deleting_the_twin_once_found(store: Store, monkeypatch: pytest.MonkeyPatch, twin: str) -> None:
    """Let the first lookup find ``twin`` and then delete it, as a concurrent DELETE would."""
    find = store.find_dedup

    def find_then_delete(tenant: str, key: str) -> str | None:
        found = find(tenant, key)
        if found == twin:
            store.delete(twin)
        return found

    monkeypatch.setattr(store, "find_dedup", find_then_delete)


def test_a_batch_whose_twin_is_deleted_meanwhile_queues_the_request(service: JobService, store: Store,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    twin = service.submit("t1", request()).job
    finish(store, twin.id)
    _deleting_the_twin_once_found(store, monkeypatch, twin.id)
    sub = service.submit_batch("t1", [request(), request(grip_force_n=45.0)], "sweep-1")
    jobs = [store.get_owned("t1", i) for i in sub.batch.job_ids]
    assert twin.id not in sub.batch.job_ids and [j.status for j in jobs] == ["queued", "queued"]
    assert service.submit_batch("t1", [request(), request(grip_force_n=45.0)], "sweep-1").batch.id == sub.batch.id


def test_a_key_whose_twin_is_deleted_meanwhile_queues_the_request(service: JobService, store: Store,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    twin = service.submit("t1", request()).job
    finish(store, twin.id)
    _deleting_the_twin_once_found(store, monkeypatch, twin.id)
    sub = service.submit("t1", request(), "retry-safe")
    assert sub.created and sub.job.status == "queued"
    assert service.submit("t1", request(), "retry-safe").job.id == sub.job.id


def test_an_insert_reusing_a_deleted_job_writes_nothing(store: Store) -> None:
    kept = JobRecord(id="kept", tenant="t1", request=REQ, model_version=MODEL_VERSION, dedup_key="k",
                     created_at=1.0, updated_at=1.0, enqueued_at=1.0)
    store.insert([kept])
    new = kept.model_copy(update={"id": "new"})
    claim = IdempotencyClaim(tenant="t1", scope="batch", key="b", target="B", body_hash="h", created_at=time.time())
    with pytest.raises(ReusedJobGone):
        store.insert([new], BatchRecord(id="B", tenant="t1", job_ids=["new", "kept", "gone"], created_at=1.0), claim,
                     reused=["kept", "gone"])
    assert store.get("new") is None and store.get_batch("B") is None
    assert store.insert([new], None, claim, reused=["kept"]) is None  # the key was not taken


def test_deleting_one_succeeded_twin_keeps_the_other_as_the_stored_result(service: JobService, store: Store) -> None:
    """Twins (the same request queued twice) both succeed; the later took the dedup entry, and
    deleting it made the service forget the earlier: the next identical request ran again."""
    first, second = (service.submit("t1", request()).job for _ in range(2))
    for job in (first, second):
        finish(store, job.id)
    service.cancel_or_delete("t1", second.id)
    again = service.submit("t1", request())
    assert again.deduplicated and again.job.id == first.id
    service.cancel_or_delete("t1", first.id)
    assert service.submit("t1", request()).created
