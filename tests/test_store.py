"""The job store's semantics, the same tests on both back ends (SQLite and the real Redis)."""

from __future__ import annotations

import random
import threading
import time
import uuid

import pytest

from conftest import REDIS_URL
from worker.store import BatchRecord, IdempotencyClaim, JobRecord, Store, dedup_key
from worker.store_redis import RedisStore

REQ = {"grip_force_n": 30.0, "mesh": {"resolution": "coarse"}, "analyses": ["grip"]}


def new_job(tenant: str = "t1", request: dict | None = None, now: float | None = None) -> JobRecord:
    now = time.time() if now is None else now
    doc = request or REQ
    return JobRecord(id=str(uuid.uuid4()), tenant=tenant, request=doc, model_version="m",
                     dedup_key=dedup_key(doc, "m", {}), created_at=now, updated_at=now, enqueued_at=now)


def test_insert_and_get_roundtrip(store: Store) -> None:
    job = new_job()
    assert store.insert([job]) is None
    got = store.get(job.id)
    assert got is not None and got.status == "queued" and got.request == REQ and got.seq == job.seq > 0
    assert store.get_owned("t1", job.id) is not None
    assert store.get_owned("t2", job.id) is None
    assert store.get("no-such-job") is None


def test_acquire_is_conditional(store: Store) -> None:
    job = new_job()
    store.insert([job])
    now = time.time()
    first = store.acquire(job.id, "w1", now, 30.0)
    assert first is not None and first.status == "running" and first.attempts == 1
    assert first.lease_owner == "w1" and first.lease_expires_at == pytest.approx(now + 30.0)
    assert store.acquire(job.id, "w2", now, 30.0) is None  # a duplicate delivery does nothing
    assert store.get(job.id).lease_owner == "w1"


def test_concurrent_acquire_has_one_winner(store: Store) -> None:
    job = new_job()
    store.insert([job])
    winners: list[str] = []
    barrier = threading.Barrier(6)

    def grab(owner: str) -> None:
        barrier.wait()
        if store.acquire(job.id, owner, time.time(), 30.0) is not None:
            winners.append(owner)

    threads = [threading.Thread(target=grab, args=(f"w{i}",)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(winners) == 1
    assert store.get(job.id).lease_owner == winners[0] and store.get(job.id).attempts == 1


def test_only_the_owner_renews_and_finishes(store: Store) -> None:
    job = new_job()
    store.insert([job])
    store.acquire(job.id, "w1", time.time(), 5.0)
    assert store.renew(job.id, "intruder", time.time(), 5.0, "grip", 0.5) is None
    renewed = store.renew(job.id, "w1", time.time() + 1, 5.0, "grip", 0.5)
    assert renewed is not None and renewed.stage == "grip" and renewed.fraction == 0.5
    assert store.complete(job.id, "intruder", time.time(), "{}", {}) is None
    assert store.fail(job.id, "intruder", time.time(), {"type": "x"}) is None
    assert store.result(job.id) is None and store.get(job.id).status == "running"


def test_complete_writes_result_artifacts_and_dedup_together(store: Store) -> None:
    job = new_job()
    store.insert([job])
    store.acquire(job.id, "w1", time.time(), 5.0)
    assert store.find_dedup("t1", job.dedup_key) is None
    done = store.complete(job.id, "w1", time.time(), '{"answer": 42}', {"model.vtu": b"<VTKFile/>\x00\xff"})
    assert done is not None and done.status == "succeeded" and done.artifacts == ["model.vtu"]
    assert done.lease_owner is None and done.finished_at is not None
    assert store.result(job.id) == '{"answer": 42}'
    assert store.artifact(job.id, "model.vtu") == b"<VTKFile/>\x00\xff"
    assert store.find_dedup("t1", job.dedup_key) == job.id
    assert store.find_dedup("t2", job.dedup_key) is None  # dedup is per tenant
    assert store.complete(job.id, "w1", time.time(), '{"answer": 0}', {}) is None  # written once
    assert store.result(job.id) == '{"answer": 42}'


def test_fail_keeps_the_problem(store: Store) -> None:
    job = new_job()
    store.insert([job])
    store.acquire(job.id, "w1", time.time(), 5.0)
    problem = {"type": "not-converged", "stage": "grip", "message": "residual 3e-2 N after 40 iterations"}
    failed = store.fail(job.id, "w1", time.time(), problem)
    assert failed is not None and failed.status == "failed" and store.get(job.id).error == problem
    assert store.find_dedup("t1", job.dedup_key) is None


def test_cancel_queued_and_running(store: Store) -> None:
    queued, running = new_job(), new_job()
    store.insert([queued, running])
    store.acquire(running.id, "w1", time.time(), 5.0)
    assert store.cancel("t2", queued.id, time.time()) is None  # not the owner's tenant
    assert store.cancel("t1", queued.id, time.time()).status == "cancelled"
    assert store.acquire(queued.id, "w2", time.time(), 5.0) is None  # cancelled job never starts
    flagged = store.cancel("t1", running.id, time.time())
    assert flagged is not None and flagged.status == "running" and flagged.cancel_requested
    assert store.renew(running.id, "w1", time.time(), 5.0, "grip", 0.1).cancel_requested
    stopped = store.mark_cancelled(running.id, "w1", time.time(), "grip")
    assert stopped.status == "cancelled" and stopped.error["stage"] == "grip"


def test_an_attempt_past_the_hard_time_limit_fails_instead_of_being_requeued(store: Store) -> None:
    """Celery kills a process at the hard time limit; its lease then expires. A rerun would be
    killed again, so the job fails ``time-limit-exceeded`` instead of spending its attempts."""
    short, long = new_job(), new_job()
    store.insert([short, long])
    t = time.time()
    for job in (short, long):
        assert store.acquire(job.id, "w1", t, 2.0) is not None
    assert store.renew(long.id, "w1", t + 100.5, 2.0) is not None  # its keeper renewed until the kill
    assert store.requeue_expired(short.id, t + 3.0, max_attempts=3, time_limit_s=100.0).status == "queued"
    killed = store.requeue_expired(long.id, t + 103.0, max_attempts=3, time_limit_s=100.0)
    assert (killed.status, killed.error["type"], killed.attempts) == ("failed", "time-limit-exceeded", 1)
    assert store.acquire(short.id, "w2", t + 200.0, 2.0).attempt_started_at == t + 200.0


def test_an_attempt_reaped_long_after_its_worker_died_is_requeued(store: Store) -> None:
    """A worker killed 5 s into its job, and no worker up for longer than the hard limit (a
    redeploy after ``docker compose stop -t 0``): the attempt ran 5 s, so the first reaper to
    run requeues the job; it failed ``time-limit-exceeded`` ("ran 500 s") instead."""
    job = new_job()
    store.insert([job])
    t = time.time()
    store.acquire(job.id, "w1", t, 2.0)
    assert store.renew(job.id, "w1", t + 5.0, 2.0, "grip", 0.4) is not None
    again = store.requeue_expired(job.id, t + 500.0, max_attempts=3, time_limit_s=100.0)
    assert (again.status, again.attempts, again.error) == ("queued", 1, None)


def test_the_reaper_fails_an_attempt_killed_at_the_hard_time_limit(store: Store, tmp_path) -> None:
    from worker.config import Settings
    from worker.reaper import Reaper

    settings = Settings(data_dir=tmp_path, api_keys=("k",), soft_time_limit_s=1.0, hard_time_limit_s=2.0)
    killed, lost = new_job(), new_job()
    store.insert([killed, lost])
    now = time.time()
    assert store.acquire(killed.id, "w1", now - 10.0, 1.0) is not None
    assert store.renew(killed.id, "w1", now - 7.5, 1.0) is not None       # held its lease 3.5 s, gone since
    assert store.acquire(lost.id, "w1", now - 1.5, 1.0) is not None       # held it 1 s, gone since
    sent: list[str] = []
    done = Reaper(settings, store, sent.append, "reaper").tick()
    assert done["failed"] == [killed.id] and done["requeued"] == sent == [lost.id]
    assert store.get(killed.id).error["type"] == "time-limit-exceeded"


def test_expired_lease_is_requeued_within_budget_then_fails(store: Store) -> None:
    job = new_job()
    store.insert([job])
    t = time.time()
    for attempt in (1, 2):
        assert store.acquire(job.id, f"w{attempt}", t, 2.0).attempts == attempt
        assert store.expired_leases(t + 1.0) == []
        assert store.expired_leases(t + 3.0) == [job.id]
        again = store.requeue_expired(job.id, t + 3.0, max_attempts=2)
        if attempt == 1:
            assert again.status == "queued" and again.lease_owner is None
            assert store.renew(job.id, "w1", t + 3.0, 2.0) is None  # the dead worker's lease is gone
        t += 3.0
    assert again.status == "failed" and again.error["type"] == "attempts-exhausted"
    assert again.error["last_error"]["type"] == "worker-lost"
    assert store.expired_leases(t + 100.0) == []


def test_release_requeues_then_fails_when_budget_spent(store: Store) -> None:
    job = new_job()
    store.insert([job])
    problem = {"type": "internal-error", "stage": "mesh", "message": "ConnectionError"}
    store.acquire(job.id, "w1", time.time(), 5.0)
    assert store.release(job.id, "w1", time.time(), problem, max_attempts=2).status == "queued"
    store.acquire(job.id, "w2", time.time(), 5.0)
    spent = store.release(job.id, "w2", time.time(), problem, max_attempts=2)
    assert spent.status == "failed" and spent.attempts == 2 and spent.error["last_error"] == problem


def test_stale_queued_jobs_are_resent_once(store: Store) -> None:
    t = time.time()
    job = new_job(now=t - 100.0)
    store.insert([job])
    assert store.stale_queued(t - 200.0) == []
    assert store.stale_queued(t - 50.0) == [job.id]
    assert store.mark_resent(job.id, t, t - 50.0) is not None
    assert store.mark_resent(job.id, t, t - 50.0) is None  # another reaper lost the race
    assert store.stale_queued(t - 50.0) == []


def test_list_newest_first_with_cursor_and_status(store: Store) -> None:
    jobs = [new_job() for _ in range(5)]
    for j in jobs:
        store.insert([j])
    store.insert([new_job(tenant="t2")])
    store.cancel("t1", jobs[1].id, time.time())
    store.cancel("t1", jobs[3].id, time.time())
    page1 = store.list_jobs("t1", None, None, 2)
    assert [j.id for j in page1] == [jobs[4].id, jobs[3].id]
    page2 = store.list_jobs("t1", None, page1[-1].seq, 2)
    assert [j.id for j in page2] == [jobs[2].id, jobs[1].id]
    assert [j.id for j in store.list_jobs("t1", None, page2[-1].seq, 2)] == [jobs[0].id]
    assert [j.id for j in store.list_jobs("t1", "cancelled", None, 10)] == [jobs[3].id, jobs[1].id]
    assert [j.id for j in store.list_jobs("t1", "queued", jobs[2].seq, 10)] == [jobs[0].id]
    assert len(store.list_jobs("t2", None, None, 10)) == 1


def test_idempotency_claim_is_taken_once(store: Store) -> None:
    a, b = new_job(), new_job()
    claim = IdempotencyClaim(tenant="t1", scope="simulation", key="k", target=a.id, body_hash="h", created_at=time.time())
    assert store.insert([a], None, claim) is None
    held = store.insert([b], None, claim.model_copy(update={"target": b.id}))
    assert held is not None and held.target == a.id
    assert store.get(b.id) is None  # nothing written by the losing request
    other = claim.model_copy(update={"tenant": "t2", "target": b.id})
    assert store.insert([b], None, other) is None  # keys are per tenant


def test_delete_removes_everything_of_a_finished_job_only(store: Store) -> None:
    job = new_job()
    claim = IdempotencyClaim(tenant="t1", scope="simulation", key="k", target=job.id, body_hash="h",
                             created_at=time.time())
    job.idempotency_key = "k"
    store.insert([job], None, claim)
    store.acquire(job.id, "w1", time.time(), 5.0)
    assert store.delete(job.id) is False  # running: cancel first
    store.complete(job.id, "w1", time.time(), "{}", {"model.vtu": b"x"})
    keep = new_job()
    store.insert([keep])
    assert store.delete(job.id) is True
    assert store.get(job.id) is None and store.result(job.id) is None
    assert store.artifact(job.id, "model.vtu") is None and store.find_dedup("t1", job.dedup_key) is None
    assert [j.id for j in store.list_jobs("t1", None, None, 10)] == [keep.id]
    fresh = new_job()
    assert store.insert([fresh], None, claim.model_copy(update={"target": fresh.id})) is None  # key free again
    assert store.delete(job.id) is False


def test_batch_insert_writes_jobs_and_batch(store: Store) -> None:
    jobs = [new_job() for _ in range(3)]
    batch = BatchRecord(id="b1-" + uuid.uuid4().hex, tenant="t1", job_ids=[j.id for j in jobs], created_at=time.time())
    assert store.insert(jobs, batch) is None
    got = store.get_batch(batch.id)
    assert got is not None and got.job_ids == [j.id for j in jobs]
    assert all(store.get(j.id) is not None for j in jobs)


def test_heartbeats(store: Store) -> None:
    t = time.time()
    assert store.live_workers(t - 5) == 0
    store.beat("w1", t)
    store.beat("w2", t - 10)
    assert store.live_workers(t - 5) == 1
    store.beat("w2", t)
    assert store.live_workers(t - 5) == 2


@pytest.mark.parametrize("max_attempts", [3, 1], ids=["within-budget", "budget-spent"])
def test_release_of_a_job_whose_cancel_was_requested_ends_it_cancelled(store: Store, max_attempts: int) -> None:
    """An infrastructure error after DELETE (202): the job must not go back to the queue, where
    ``acquire`` refuses it for its flag and it would stay ``queued`` for ever; the caller's
    cancel wins over a spent attempt budget too."""
    job = new_job()
    store.insert([job])
    store.acquire(job.id, "w1", time.time(), 5.0)
    store.cancel("t1", job.id, time.time())
    problem = {"type": "internal-error", "stage": "grip", "message": "OSError: disk full"}
    released = store.release(job.id, "w1", time.time(), problem, max_attempts=max_attempts)
    assert released is not None and released.status == "cancelled"
    assert released.error == {"type": "cancelled", "stage": "grip", "message": "cancelled at the caller's request"}
    assert released.lease_owner is None and released.finished_at is not None
    assert store.stale_queued(time.time() + 1.0) == [] and store.expired_leases(time.time() + 100.0) == []
    assert store.acquire(job.id, "w2", time.time(), 5.0) is None and store.get(job.id) == released


def test_a_queued_job_left_with_its_cancel_flag_is_cancelled_on_delivery(store: Store) -> None:
    """A job requeued with its flag set (by a release before the fix) ends on its next delivery."""
    job = new_job()
    job.cancel_requested = True
    store.insert([job])
    assert store.acquire(job.id, "w1", time.time(), 5.0) is None
    got = store.get(job.id)
    assert got.status == "cancelled" and got.error["type"] == "cancelled" and got.error["stage"] == "queued"
    assert got.attempts == 0 and store.stale_queued(time.time() + 1.0) == []


def test_delete_keeps_a_claim_that_points_to_another_job(store: Store) -> None:
    """A key reused after its claim expired (24 h) points to the newer job; deleting the older job
    must leave that claim, or a retry of the newer request makes a duplicate."""
    old = new_job()
    old.idempotency_key = "k"
    store.insert([old])  # its claim on "k" has expired and been replaced by the newer one's
    newer = new_job()
    newer.idempotency_key = "k"
    claim = IdempotencyClaim(tenant="t1", scope="simulation", key="k", target=newer.id, body_hash="h",
                             created_at=time.time())
    assert store.insert([newer], None, claim) is None
    store.acquire(old.id, "w1", time.time(), 5.0)
    store.complete(old.id, "w1", time.time(), "{}", {})
    assert store.delete(old.id) is True
    retry = new_job()
    held = store.insert([retry], None, claim.model_copy(update={"target": retry.id}))
    assert held is not None and held.target == newer.id
    assert store.get(retry.id) is None


def test_drop_claim_removes_only_the_claim_still_held(store: Store) -> None:
    a, b = new_job(), new_job()
    claim = IdempotencyClaim(tenant="t1", scope="simulation", key="k", target=a.id, body_hash="h",
                             created_at=time.time())
    store.insert([a], None, claim)
    assert store.drop_claim(claim.model_copy(update={"target": b.id})) is False  # not the one held
    assert store.drop_claim(claim.model_copy(update={"tenant": "t2"})) is False
    assert store.insert([], None, claim.model_copy(update={"target": b.id})).target == a.id
    assert store.drop_claim(claim) is True
    assert store.drop_claim(claim) is False
    assert store.insert([b], None, claim.model_copy(update={"target": b.id})) is None
    assert store.drop_claim(claim) is False  # b's claim replaced it: kept
    assert store.insert([], None, claim).target == b.id


def test_jobs_become_visible_in_seq_order(store: Store) -> None:
    """While others submit, every newest-first page is a run of consecutive seqs: a job is never
    visible before one with a smaller seq, which a pager that passed it would never see."""
    stop = threading.Event()

    def submit() -> None:
        while not stop.is_set():
            store.insert([new_job()] if random.random() < 0.8 else [new_job(), new_job()])

    threads = [threading.Thread(target=submit) for _ in range(4)]
    for t in threads:
        t.start()
    gaps: list[tuple[int, int]] = []
    pages = 0
    try:
        deadline = time.time() + 2.0
        while time.time() < deadline and not gaps:
            seqs = [j.seq for j in store.list_jobs("t1", None, None, 50)]
            gaps += [(a, b) for a, b in zip(seqs, seqs[1:]) if a - b != 1]
            pages += 1
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert gaps == [], f"seqs missing between (newer, older) on page {pages}: {gaps}"
    assert pages > 20


def _statuses(store: Store) -> dict[str, list[str]]:
    return {s: [j.id for j in store.list_jobs("t1", s, None, 100)] for s in ("queued", "running", "succeeded")}


def test_listing_by_status_follows_every_transition(store: Store) -> None:
    a, b, c = new_job(), new_job(), new_job()
    store.insert([a, b, c])
    store.acquire(b.id, "w", time.time(), 30.0)
    store.acquire(c.id, "w", time.time(), 30.0)
    store.complete(c.id, "w", time.time(), "{}", {})
    assert _statuses(store) == {"queued": [a.id], "running": [b.id], "succeeded": [c.id]}
    store.delete(c.id)
    assert _statuses(store)["succeeded"] == []


def test_a_redis_store_from_before_the_status_index_gets_it_built(store: Store) -> None:
    """A store written by an earlier version has no ``status:`` keys: the first store object to
    open it builds them; an entry in the wrong index (a transition racing the build) is not served."""
    if not isinstance(store, RedisStore):
        pytest.skip("the index is the Redis back end's")
    a, b = new_job(), new_job()
    store.insert([a, b])
    store.acquire(b.id, "w", time.time(), 30.0)
    store.r.delete(store._k("schema"), *store.r.keys(store._k("status", "*")))
    reopened = RedisStore(REDIS_URL, store.prefix)
    assert _statuses(reopened) == {"queued": [a.id], "running": [b.id], "succeeded": []}
    assert reopened.r.zrange(reopened._status_key("t1", "queued"), 0, -1) == [a.id.encode()]
    reopened.r.zadd(reopened._status_key("t1", "succeeded"), {a.id: a.seq})
    assert _statuses(reopened)["succeeded"] == []
