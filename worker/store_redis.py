"""Redis back end of the job store (production; Redis is the broker too).

Keys, all under ``{prefix}:``::

    job:{id}            JSON job record                 result:{id}        JSON result document
    artifact:{id}:{n}   bytes (model.vtu)               batch:{id}         JSON batch record
    tenant:{t}          zset job id -> seq (listing)    seq                counter for seq
    status:{t}:{s}      zset job id -> seq, the tenant's jobs in status s (listing by status)
    running             zset job id -> lease expiry     queued             zset job id -> enqueued_at
    dedup:{t}:{key}     id of the succeeded job         idem:{t}:{scope}:{key}  JSON claim, 24 h TTL
    twins:{t}:{key}     set of the succeeded jobs of that key (dedup falls back on them)
    workers             zset worker id -> last beat

A transition WATCHes the job key, reads, and writes the record, its index entries and any result
in one MULTI/EXEC; a concurrent write aborts the EXEC and the transition is re-read and retried
(redis-py's ``Redis.transaction``). An insert is one Lua script (``_INSERT``): the claim check,
the ``seq`` allocation and every write run as one step, so jobs become visible in ``seq`` order
and a newest-first pager that has passed a ``seq`` never misses a job committed after it.

A store written before the ``status:`` index existed gets it built once, when a store object
first lists by status and finds ``schema`` below ``SCHEMA_VERSION`` (``_build_status_index``);
until then (a Redis that refuses the writes, say) listing by status reads the tenant's records
as before. Listing by status still checks each record's status, so an entry left stale by a
transition racing the build is never served. Workers of an earlier version do not keep the index: a job they finish
after it was built is missing from listings by status (not from the plain listing), so a
deployment stops them before starting this version's.
"""

from __future__ import annotations

from typing import Sequence

import redis

from worker.store import (IDEMPOTENCY_TTL_S, WORKER_FORGET_S, BatchRecord, Change, Completion, IdempotencyClaim,
                          JobRecord, ReusedJobGone, Store, TERMINAL)

_LIST_CHUNK = 200

SCHEMA_VERSION = 2
"""1: no ``status:`` index; 2: the index."""

_INSERT = """
-- KEYS: seq counter, claim, batch, queued index, running index; then the records of the m reused
-- jobs; then per new job its record, tenant index and tenant-status index.
-- ARGV: claim JSON or '', claim TTL (s), batch JSON or '', m; then per new job its id, record JSON
-- without seq, the index it goes in ('queued', 'running' or '') and its score there.
-- Returns the claim already held for the key, -1 if a reused job is gone (nothing written), or the
-- last seq allocated (0 for no jobs).
if ARGV[1] ~= '' then
    local held = redis.call('GET', KEYS[2])
    if held then return held end
end
local m = tonumber(ARGV[4])
for j = 1, m do
    if redis.call('EXISTS', KEYS[5 + j]) == 0 then return -1 end
end
local n = (#KEYS - 5 - m) / 3
local last = 0
if n > 0 then last = redis.call('INCRBY', KEYS[1], n) end
for i = 1, n do
    local seq = last - n + i
    local id, body, index, score = ARGV[4 * i + 1], ARGV[4 * i + 2], ARGV[4 * i + 3], ARGV[4 * i + 4]
    redis.call('SET', KEYS[3 + m + 3 * i], '{"seq":' .. string.format('%d', seq) .. ',' .. string.sub(body, 2))
    redis.call('ZADD', KEYS[4 + m + 3 * i], seq, id)
    redis.call('ZADD', KEYS[5 + m + 3 * i], seq, id)
    if index == 'queued' then redis.call('ZADD', KEYS[4], score, id) end
    if index == 'running' then redis.call('ZADD', KEYS[5], score, id) end
end
if ARGV[3] ~= '' then redis.call('SET', KEYS[3], ARGV[3]) end
if ARGV[1] ~= '' then redis.call('SET', KEYS[2], ARGV[1], 'EX', ARGV[2]) end
return last
"""


class RedisStore(Store):
    def __init__(self, url: str, prefix: str) -> None:
        self.r = redis.Redis.from_url(url, socket_timeout=10.0, socket_connect_timeout=5.0,
                                      health_check_interval=30)
        self.prefix = prefix
        self._insert = self.r.register_script(_INSERT)
        self._status_indexed = False

    def _build_status_index(self) -> None:
        """Put every stored job in its ``status:`` index (a store written before it existed)."""
        for tenant_key in self.r.scan_iter(match=self._k("tenant", "*"), count=1000):
            tenant = tenant_key.decode()[len(self._k("tenant", "")):]
            ids = [i.decode() for i in self.r.zrange(tenant_key, 0, -1)]
            for start in range(0, len(ids), _LIST_CHUNK):
                pipe = self.r.pipeline(transaction=False)
                for raw in self.r.mget([self._k("job", i) for i in ids[start:start + _LIST_CHUNK]]):
                    if raw is not None:
                        job = JobRecord.model_validate_json(raw)
                        pipe.zadd(self._status_key(tenant, job.status), {job.id: job.seq})
                pipe.execute()
        self.r.set(self._k("schema"), SCHEMA_VERSION)

    def _status_key(self, tenant: str, status: str) -> str:
        return self._k("status", tenant, status)

    def _status_index_or_tenant(self, tenant: str, status: str) -> str:
        """The index to list ``status`` jobs from: the status index (built first if this store
        predates it), or the tenant's whole listing while the index cannot be built (a full or
        read-only Redis refuses the build's writes)."""
        if not self._status_indexed:
            try:
                if int(self.r.get(self._k("schema")) or 1) < SCHEMA_VERSION:
                    self._build_status_index()
            except (redis.exceptions.ReadOnlyError, redis.exceptions.OutOfMemoryError):
                return self._k("tenant", tenant)
            self._status_indexed = True
        return self._status_key(tenant, status)

    def _k(self, *parts: str) -> str:
        return ":".join((self.prefix, *parts))

    def ping(self) -> None:
        self.r.ping()

    def _write(self, pipe: redis.client.Pipeline, job: JobRecord, old_status: str) -> None:
        """Queue the record and its index entries on a MULTI pipeline (``old_status``: the
        stored record's)."""
        pipe.set(self._k("job", job.id), job.model_dump_json())
        if job.status != old_status:
            pipe.zrem(self._status_key(job.tenant, old_status), job.id)
            pipe.zadd(self._status_key(job.tenant, job.status), {job.id: job.seq})
        if job.status == "running":
            pipe.zadd(self._k("running"), {job.id: job.lease_expires_at or 0.0})
        else:
            pipe.zrem(self._k("running"), job.id)
        if job.status == "queued":
            pipe.zadd(self._k("queued"), {job.id: job.enqueued_at})
        else:
            pipe.zrem(self._k("queued"), job.id)

    def insert(self, jobs: list[JobRecord], batch: BatchRecord | None = None,
               claim: IdempotencyClaim | None = None, reused: Sequence[str] = ()) -> IdempotencyClaim | None:
        """One ``_INSERT`` script: the record is written with ``seq`` spliced in by the script,
        which is the only place that knows it (keys unused by this call are given as ``seq``)."""
        seq = self._k("seq")
        keys = [seq, seq if claim is None else self._k("idem", claim.tenant, claim.scope, claim.key),
                seq if batch is None else self._k("batch", batch.id), self._k("queued"), self._k("running")]
        wanted = sorted(set(reused))
        keys += [self._k("job", job_id) for job_id in wanted]
        args: list[str | float] = ["" if claim is None else claim.model_dump_json(), int(IDEMPOTENCY_TTL_S),
                                   "" if batch is None else batch.model_dump_json(), len(wanted)]
        for job in jobs:
            keys += [self._k("job", job.id), self._k("tenant", job.tenant), self._status_key(job.tenant, job.status)]
            args += [job.id, job.model_dump_json(exclude={"seq"}), *_index(job)]
        reply = self._insert(keys=keys, args=args)
        if isinstance(reply, bytes):
            return IdempotencyClaim.model_validate_json(reply)
        if reply == -1:
            raise ReusedJobGone
        for i, job in enumerate(jobs):
            job.seq = int(reply) - len(jobs) + 1 + i
        return None

    def drop_claim(self, claim: IdempotencyClaim) -> bool:
        key = self._k("idem", claim.tenant, claim.scope, claim.key)

        def attempt(pipe: redis.client.Pipeline) -> bool:
            raw = pipe.get(key)
            if raw is None or IdempotencyClaim.model_validate_json(raw) != claim:
                pipe.unwatch()
                return False
            pipe.multi()
            pipe.delete(key)
            return True

        return self.r.transaction(attempt, key, value_from_callable=True)

    def get(self, job_id: str) -> JobRecord | None:
        raw = self.r.get(self._k("job", job_id))
        return None if raw is None else JobRecord.model_validate_json(raw)

    def _cas(self, job_id: str, change: Change, completion: Completion | None) -> JobRecord | None:
        key = self._k("job", job_id)

        def attempt(pipe: redis.client.Pipeline) -> JobRecord | None:
            raw = pipe.get(key)
            old = None if raw is None else JobRecord.model_validate_json(raw)
            new = None if old is None else change(old)
            if old is None or new is None:
                pipe.unwatch()
                return None
            pipe.multi()
            self._write(pipe, new, old.status)
            if completion is not None:
                pipe.set(self._k("result", job_id), completion.document)
                for name, data in completion.artifacts.items():
                    pipe.set(self._k("artifact", job_id, name), data)
                pipe.set(self._k("dedup", new.tenant, new.dedup_key), job_id)
                pipe.sadd(self._k("twins", new.tenant, new.dedup_key), job_id)
            return new

        return self.r.transaction(attempt, key, value_from_callable=True)

    def list_jobs(self, tenant: str, status: str | None, before_seq: int | None,
                  limit: int) -> list[JobRecord]:
        found: list[JobRecord] = []
        upper = "+inf" if before_seq is None else f"({before_seq}"
        index = self._k("tenant", tenant) if status is None else self._status_index_or_tenant(tenant, status)
        while len(found) < limit:
            pairs = self.r.zrevrangebyscore(index, upper, "-inf",
                                            start=0, num=_LIST_CHUNK, withscores=True)
            if not pairs:
                break
            ids = [i.decode() for i, _ in pairs]
            docs = self.r.mget([self._k("job", i) for i in ids])
            for raw in docs:
                if raw is not None:
                    job = JobRecord.model_validate_json(raw)
                    if status is None or job.status == status:
                        found.append(job)
            upper = f"({int(pairs[-1][1])}"
        return found[:limit]

    def find_dedup(self, tenant: str, key: str) -> str | None:
        """The last twin to succeed, or any other still stored (the dedup entry goes with its job)."""
        raw = self.r.get(self._k("dedup", tenant, key))
        if raw is not None and self._succeeded(raw.decode()):
            return raw.decode()
        return next((i.decode() for i in sorted(self.r.smembers(self._k("twins", tenant, key)))
                     if self._succeeded(i.decode())), None)

    def _succeeded(self, job_id: str) -> bool:
        job = self.get(job_id)
        return job is not None and job.status == "succeeded"

    def expired_leases(self, now: float) -> list[str]:
        return [i.decode() for i in self.r.zrangebyscore(self._k("running"), "-inf", f"({now}")]

    def stale_queued(self, before: float) -> list[str]:
        return [i.decode() for i in self.r.zrangebyscore(self._k("queued"), "-inf", f"({before}")]

    def delete(self, job_id: str) -> bool:
        key = self._k("job", job_id)

        def attempt(pipe: redis.client.Pipeline) -> bool:
            raw = pipe.get(key)
            job = None if raw is None else JobRecord.model_validate_json(raw)
            if job is None or job.status not in TERMINAL:
                pipe.unwatch()
                return False
            dedup = self._k("dedup", job.tenant, job.dedup_key)
            idem = self._k("idem", job.tenant, "simulation", job.idempotency_key or "")
            pipe.watch(dedup, idem)
            drop = [k for k, v in ((dedup, pipe.get(dedup)), (idem, pipe.get(idem)))
                    if v is not None and _points_to(k == dedup, v, job_id)]
            pipe.multi()
            pipe.delete(key, self._k("result", job_id), *[self._k("artifact", job_id, n) for n in job.artifacts], *drop)
            pipe.zrem(self._k("tenant", job.tenant), job_id)
            pipe.zrem(self._status_key(job.tenant, job.status), job_id)
            pipe.srem(self._k("twins", job.tenant, job.dedup_key), job_id)
            pipe.zrem(self._k("running"), job_id)
            pipe.zrem(self._k("queued"), job_id)
            return True

        return self.r.transaction(attempt, key, value_from_callable=True)

    def result(self, job_id: str) -> str | None:
        raw = self.r.get(self._k("result", job_id))
        return None if raw is None else raw.decode()

    def artifact(self, job_id: str, name: str) -> bytes | None:
        raw = self.r.get(self._k("artifact", job_id, name))
        return None if raw is None else bytes(raw)

    def get_batch(self, batch_id: str) -> BatchRecord | None:
        raw = self.r.get(self._k("batch", batch_id))
        return None if raw is None else BatchRecord.model_validate_json(raw)

    def beat(self, worker_id: str, now: float) -> None:
        with self.r.pipeline() as pipe:
            pipe.zadd(self._k("workers"), {worker_id: now})
            pipe.zremrangebyscore(self._k("workers"), "-inf", f"({now - WORKER_FORGET_S}")
            pipe.execute()

    def live_workers(self, since: float) -> int:
        return int(self.r.zcount(self._k("workers"), since, "+inf"))

    def close(self) -> None:
        self.r.close()


def _index(job: JobRecord) -> tuple[str, float]:
    """The status index a new record goes in and its score there, as ``_write`` keeps them."""
    if job.status == "running":
        return "running", job.lease_expires_at or 0.0
    return ("queued", job.enqueued_at) if job.status == "queued" else ("", 0.0)


def _points_to(is_dedup: bool, value: bytes, job_id: str) -> bool:
    """Whether a dedup entry (a bare id) or an idempotency claim (JSON) refers to ``job_id``."""
    if is_dedup:
        return value.decode() == job_id
    return IdempotencyClaim.model_validate_json(value).target == job_id
