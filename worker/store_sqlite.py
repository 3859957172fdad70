"""SQLite back end of the job store: the embedded default, one file under ``HAVSIM_DATA_DIR``.

WAL journal so the API and the worker processes read while one writes. A job row keeps the whole
record as JSON in ``doc`` plus the columns the queries need, written from the same record in
one statement. A transition reads the row, then writes ``UPDATE ... WHERE id = ? AND version = ?``
inside ``BEGIN IMMEDIATE`` together with its side writes; zero rows updated means another
writer won, and the transition is re-read and retried.
"""

from __future__ import annotations

import os
import sqlite3
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

from worker.store import (IDEMPOTENCY_TTL_S, WORKER_FORGET_S, BatchRecord, Change, Completion, IdempotencyClaim,
                          JobRecord, ReusedJobGone, Store, TERMINAL)

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    tenant TEXT NOT NULL,
    status TEXT NOT NULL,
    version INTEGER NOT NULL,
    lease_expires_at REAL,
    enqueued_at REAL NOT NULL,
    doc TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS jobs_tenant ON jobs (tenant, seq);
CREATE INDEX IF NOT EXISTS jobs_tenant_status ON jobs (tenant, status, seq);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, lease_expires_at);
CREATE TABLE IF NOT EXISTS results (job_id TEXT PRIMARY KEY, document TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS artifacts (job_id TEXT NOT NULL, name TEXT NOT NULL, data BLOB NOT NULL,
                                      PRIMARY KEY (job_id, name));
CREATE TABLE IF NOT EXISTS dedup (tenant TEXT NOT NULL, key TEXT NOT NULL, job_id TEXT NOT NULL,
                                  PRIMARY KEY (tenant, key));
CREATE TABLE IF NOT EXISTS dedup_twins (tenant TEXT NOT NULL, key TEXT NOT NULL, job_id TEXT NOT NULL,
                                        PRIMARY KEY (tenant, key, job_id));
CREATE TABLE IF NOT EXISTS idempotency (tenant TEXT NOT NULL, scope TEXT NOT NULL, key TEXT NOT NULL,
                                        doc TEXT NOT NULL, created_at REAL NOT NULL,
                                        PRIMARY KEY (tenant, scope, key));
CREATE TABLE IF NOT EXISTS batches (id TEXT PRIMARY KEY, doc TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS workers (id TEXT PRIMARY KEY, beat_at REAL NOT NULL);
"""


class SqliteStore(Store):
    """Store in one SQLite file; a connection per thread and process (sqlite3 objects are neither)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        self._db().executescript(SCHEMA)

    def _db(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None or self._local.pid != os.getpid():
            conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute("PRAGMA busy_timeout=30000")
            self._local.conn, self._local.pid = conn, os.getpid()
        return conn

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        db = self._db()
        db.execute("BEGIN IMMEDIATE")
        try:
            yield db
        except BaseException:
            db.execute("ROLLBACK")
            raise
        db.execute("COMMIT")

    def ping(self) -> None:
        self._db().execute("SELECT 1").fetchone()

    def insert(self, jobs: list[JobRecord], batch: BatchRecord | None = None,
               claim: IdempotencyClaim | None = None, reused: Sequence[str] = ()) -> IdempotencyClaim | None:
        with self._tx() as db:
            if claim is not None:
                row = db.execute("SELECT doc FROM idempotency WHERE tenant=? AND scope=? AND key=? "
                                 "AND created_at > ?", (claim.tenant, claim.scope, claim.key,
                                                         claim.created_at - IDEMPOTENCY_TTL_S)).fetchone()
                if row is not None:
                    return IdempotencyClaim.model_validate_json(row[0])
            wanted = sorted(set(reused))
            if wanted and db.execute(f"SELECT COUNT(*) FROM jobs WHERE id IN ({','.join('?' * len(wanted))})",
                                     wanted).fetchone()[0] != len(wanted):
                raise ReusedJobGone
            if claim is not None:
                db.execute("INSERT OR REPLACE INTO idempotency VALUES (?, ?, ?, ?, ?)",
                           (claim.tenant, claim.scope, claim.key, claim.model_dump_json(), claim.created_at))
            for job in jobs:
                cur = db.execute("INSERT INTO jobs (id, tenant, status, version, lease_expires_at, "
                                 "enqueued_at, doc) VALUES (?, ?, ?, ?, ?, ?, '')",
                                 (job.id, job.tenant, job.status, job.version, job.lease_expires_at,
                                  job.enqueued_at))
                job.seq = int(cur.lastrowid or 0)
                db.execute("UPDATE jobs SET doc=? WHERE seq=?", (job.model_dump_json(), job.seq))
            if batch is not None:
                db.execute("INSERT INTO batches VALUES (?, ?)", (batch.id, batch.model_dump_json()))
        return None

    def drop_claim(self, claim: IdempotencyClaim) -> bool:
        with self._tx() as db:
            if _held(db, claim.tenant, claim.scope, claim.key) != claim:
                return False
            db.execute("DELETE FROM idempotency WHERE tenant=? AND scope=? AND key=?",
                       (claim.tenant, claim.scope, claim.key))
        return True

    def get(self, job_id: str) -> JobRecord | None:
        row = self._db().execute("SELECT doc FROM jobs WHERE id=?", (job_id,)).fetchone()
        return None if row is None else JobRecord.model_validate_json(row[0])

    def _cas(self, job_id: str, change: Change, completion: Completion | None) -> JobRecord | None:
        while True:
            old = self.get(job_id)
            new = None if old is None else change(old)
            if old is None or new is None:
                return None
            with self._tx() as db:
                cur = db.execute("UPDATE jobs SET status=?, version=?, lease_expires_at=?, enqueued_at=?, "
                                 "doc=? WHERE id=? AND version=?",
                                 (new.status, new.version, new.lease_expires_at, new.enqueued_at,
                                  new.model_dump_json(), job_id, old.version))
                if cur.rowcount == 1 and completion is not None:
                    db.execute("INSERT OR REPLACE INTO results VALUES (?, ?)", (job_id, completion.document))
                    db.executemany("INSERT OR REPLACE INTO artifacts VALUES (?, ?, ?)",
                                   [(job_id, n, d) for n, d in completion.artifacts.items()])
                    db.execute("INSERT OR REPLACE INTO dedup VALUES (?, ?, ?)", (new.tenant, new.dedup_key, job_id))
                    db.execute("INSERT OR IGNORE INTO dedup_twins VALUES (?, ?, ?)", (new.tenant, new.dedup_key, job_id))
            if cur.rowcount == 1:
                return new

    def list_jobs(self, tenant: str, status: str | None, before_seq: int | None,
                  limit: int) -> list[JobRecord]:
        sql = "SELECT doc FROM jobs WHERE tenant=? AND seq < ?"
        args: list[object] = [tenant, before_seq if before_seq is not None else 2**63 - 1]
        if status is not None:
            sql += " AND status=?"
            args.append(status)
        rows = self._db().execute(sql + " ORDER BY seq DESC LIMIT ?", (*args, limit)).fetchall()
        return [JobRecord.model_validate_json(r[0]) for r in rows]

    def find_dedup(self, tenant: str, key: str) -> str | None:
        """The last twin to succeed, or any other still stored (the dedup entry goes with its job)."""
        for table in ("dedup", "dedup_twins"):
            row = self._db().execute(f"SELECT d.job_id FROM {table} d JOIN jobs j ON j.id = d.job_id "
                                     "WHERE d.tenant=? AND d.key=? AND j.status='succeeded' ORDER BY j.seq LIMIT 1",
                                     (tenant, key)).fetchone()
            if row is not None:
                return str(row[0])
        return None

    def expired_leases(self, now: float) -> list[str]:
        rows = self._db().execute("SELECT id FROM jobs WHERE status='running' AND lease_expires_at < ?",
                                  (now,)).fetchall()
        return [r[0] for r in rows]

    def stale_queued(self, before: float) -> list[str]:
        rows = self._db().execute("SELECT id FROM jobs WHERE status='queued' AND enqueued_at < ?",
                                  (before,)).fetchall()
        return [r[0] for r in rows]

    def delete(self, job_id: str) -> bool:
        with self._tx() as db:
            row = db.execute("SELECT doc FROM jobs WHERE id=?", (job_id,)).fetchone()
            if row is None:
                return False
            job = JobRecord.model_validate_json(row[0])
            if job.status not in TERMINAL:
                return False
            db.execute("DELETE FROM jobs WHERE id=?", (job_id,))
            db.execute("DELETE FROM results WHERE job_id=?", (job_id,))
            db.execute("DELETE FROM artifacts WHERE job_id=?", (job_id,))
            db.execute("DELETE FROM dedup WHERE job_id=?", (job_id,))
            db.execute("DELETE FROM dedup_twins WHERE job_id=?", (job_id,))
            held = None if job.idempotency_key is None else _held(db, job.tenant, "simulation", job.idempotency_key)
            if held is not None and held.target == job_id:
                db.execute("DELETE FROM idempotency WHERE tenant=? AND scope='simulation' AND key=?",
                           (job.tenant, job.idempotency_key))
        return True

    def result(self, job_id: str) -> str | None:
        row = self._db().execute("SELECT document FROM results WHERE job_id=?", (job_id,)).fetchone()
        return None if row is None else str(row[0])

    def artifact(self, job_id: str, name: str) -> bytes | None:
        row = self._db().execute("SELECT data FROM artifacts WHERE job_id=? AND name=?",
                                 (job_id, name)).fetchone()
        return None if row is None else bytes(row[0])

    def get_batch(self, batch_id: str) -> BatchRecord | None:
        row = self._db().execute("SELECT doc FROM batches WHERE id=?", (batch_id,)).fetchone()
        return None if row is None else BatchRecord.model_validate_json(row[0])

    def beat(self, worker_id: str, now: float) -> None:
        with self._tx() as db:
            db.execute("INSERT OR REPLACE INTO workers VALUES (?, ?)", (worker_id, now))
            db.execute("DELETE FROM workers WHERE beat_at < ?", (now - WORKER_FORGET_S,))

    def live_workers(self, since: float) -> int:
        return int(self._db().execute("SELECT COUNT(*) FROM workers WHERE beat_at >= ?", (since,)).fetchone()[0])

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None and self._local.pid == os.getpid():
            conn.close()
        self._local.conn = None


def _held(db: sqlite3.Connection, tenant: str, scope: str, key: str) -> IdempotencyClaim | None:
    """The claim stored for a key, expired or not (an expired one is replaced on the next insert)."""
    row = db.execute("SELECT doc FROM idempotency WHERE tenant=? AND scope=? AND key=?",
                     (tenant, scope, key)).fetchone()
    return None if row is None else IdempotencyClaim.model_validate_json(row[0])
