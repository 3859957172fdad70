"""The runner's lease keeping, progress and cooperative cancel against the real store (both back
ends), without running the solver."""

from __future__ import annotations

import time

import pytest

from solver.errors import Cancelled
from test_store import new_job
from worker.config import Settings
from worker.runner import LeaseKeeper, ProgressReporter, run_job
from worker.store import Store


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
