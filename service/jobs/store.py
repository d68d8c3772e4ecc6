"""The job store: SQLite (WAL), one row per job and per item, each result written once.

An item moves ``queued -> running -> done | failed`` (or ``cancelled``).  A result is
written by ``UPDATE ... WHERE state = 'running'``, so an item can be finished only once; a
service killed at any moment leaves its items ``running``, and the next dispatcher (which
holds the dispatch lock, so no other is alive) puts them back in the queue.  Nothing
submitted is lost: the job and all its items are written in one transaction before the
submission is acknowledged.

Stores have a lifetime: :meth:`JobStore.purge` deletes finished jobs older than the
retention and gives the space back (``auto_vacuum = INCREMENTAL``).  Each owner has a cap
on jobs in flight and on stored bytes (:class:`QuotaExceeded`), and an idempotency key
reused with another body is refused (:class:`IdempotencyConflict`).

sqlite3's errors are translated here into :class:`StoreError`.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import sqlite3
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from caldoe.service.jobs.lines import result_line

#: An item that made its worker crash this many times is failed instead of retried.
MAX_ATTEMPTS = 3

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    owner TEXT NOT NULL,
    idempotency_key TEXT,
    created REAL NOT NULL,
    cancelled INTEGER NOT NULL DEFAULT 0,
    total INTEGER NOT NULL,
    body_hash TEXT,
    UNIQUE (owner, idempotency_key)
);
CREATE TABLE IF NOT EXISTS items (
    job_id TEXT NOT NULL REFERENCES jobs(id),
    idx INTEGER NOT NULL,
    client_id TEXT,
    action TEXT NOT NULL,
    request TEXT NOT NULL,
    state TEXT NOT NULL,
    result TEXT,
    error TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    finished REAL,
    progress TEXT,
    PRIMARY KEY (job_id, idx)
);
CREATE TABLE IF NOT EXISTS service (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL,
    updated REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS items_by_state ON items (state);
CREATE INDEX IF NOT EXISTS jobs_by_owner ON jobs (owner, created);
"""

#: Results read from SQLite at a time when streaming (memory stays flat for any job size).
PAGE = 500


class StoreError(RuntimeError):
    """The job store could not be read or written."""


class IdempotencyConflict(ValueError):
    """An idempotency key was used before by this owner with a different body."""


class QuotaExceeded(ValueError):
    """An owner has too many jobs in flight (``kind="jobs"``) or too many stored bytes
    (``kind="bytes"``)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class ItemIn:
    client_id: str | None
    action: str
    request: dict[str, Any]


@dataclass(frozen=True)
class Claimed:
    job_id: str
    idx: int
    client_id: str | None
    action: str
    request: str


@dataclass(frozen=True)
class JobRow:
    id: str
    owner: str
    created: float
    cancelled: bool
    total: int
    queued: int
    running: int
    done: int
    failed: int

    @property
    def status(self) -> str:
        if self.cancelled:
            return "cancelled"
        if self.done + self.failed >= self.total:
            return "done"
        if self.queued == self.total:
            return "queued"
        return "running"


class JobStore:
    """Jobs and items in one SQLite file."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self._connect() as db:
                db.execute("PRAGMA auto_vacuum=INCREMENTAL")  # takes effect on a new file
                db.execute("PRAGMA journal_mode=WAL")
                db.executescript(_SCHEMA)
                if db.execute("PRAGMA auto_vacuum").fetchone()[0] == 0:
                    # a store made before purging: switching needs one full VACUUM
                    db.execute("PRAGMA auto_vacuum=INCREMENTAL")
                    db.execute("VACUUM")
                columns = {r[1] for r in db.execute("PRAGMA table_info(jobs)")}
                if "body_hash" not in columns:  # a store made before idempotency checks
                    db.execute("ALTER TABLE jobs ADD COLUMN body_hash TEXT")
                item_columns = {r[1] for r in db.execute("PRAGMA table_info(items)")}
                if "progress" not in item_columns:  # a store made before item progress
                    db.execute("ALTER TABLE items ADD COLUMN progress TEXT")
        except (OSError, sqlite3.Error) as exc:
            raise StoreError(f"cannot open the job store {self.path}: {exc}") from exc

    @contextlib.contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            db.execute("PRAGMA busy_timeout=30000")
            db.execute("PRAGMA synchronous=NORMAL")
            yield db
        except sqlite3.Error as exc:
            raise StoreError(f"job store error: {exc}") from exc
        finally:
            db.close()

    # -- submission ------------------------------------------------------------------------

    def create_job(
        self,
        *,
        owner: str,
        items: Sequence[ItemIn],
        idempotency_key: str | None = None,
        max_in_flight: int | None = None,
        max_bytes: int | None = None,
    ) -> tuple[str, bool]:
        """Store a job and its items atomically; returns ``(job_id, created)``.

        With an idempotency key already used by this owner, the existing job is returned if
        the body is the same, and :class:`IdempotencyConflict` is raised if it is not.
        ``max_in_flight`` (jobs not yet finished) and ``max_bytes`` (requests and results
        stored) cap what one owner may hold; :class:`QuotaExceeded` says which.
        """
        job_id = uuid.uuid4().hex
        texts = [json.dumps(it.request) for it in items]
        digest = hashlib.sha256(
            json.dumps([[it.client_id, it.action, t] for it, t in zip(items, texts)]).encode()
        ).hexdigest()
        with self._connect() as db:
            if idempotency_key is not None:
                existing = self._existing(db, owner, idempotency_key, digest)
                if existing:
                    return existing, False
            try:
                db.execute("BEGIN IMMEDIATE")
                self._check_quota(db, owner, sum(map(len, texts)), max_in_flight, max_bytes)
                db.execute(
                    "INSERT INTO jobs (id, owner, idempotency_key, created, total, body_hash) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    (job_id, owner, idempotency_key, time.time(), len(items), digest),
                )
                db.executemany(
                    "INSERT INTO items (job_id, idx, client_id, action, request, state) "
                    "VALUES (?, ?, ?, ?, ?, 'queued')",
                    [
                        (job_id, i, it.client_id, it.action, t)
                        for i, (it, t) in enumerate(zip(items, texts))
                    ],
                )
                db.execute("COMMIT")
            except sqlite3.IntegrityError:
                db.execute("ROLLBACK")
                existing = self._existing(db, owner, idempotency_key, digest)
                if existing:
                    return existing, False
                raise
            except QuotaExceeded:
                db.execute("ROLLBACK")
                raise
        return job_id, True

    @staticmethod
    def _check_quota(
        db: sqlite3.Connection,
        owner: str,
        new_bytes: int,
        max_in_flight: int | None,
        max_bytes: int | None,
    ) -> None:
        if max_in_flight is not None:
            (n,) = db.execute(
                "SELECT COUNT(DISTINCT j.id) FROM jobs j JOIN items i ON i.job_id = j.id "
                "WHERE j.owner = ? AND j.cancelled = 0 AND i.state IN ('queued', 'running')",
                (owner,),
            ).fetchone()
            if n >= max_in_flight:
                raise QuotaExceeded(
                    "jobs",
                    f"{n} of your jobs are still running; at most {max_in_flight} at once "
                    "(CALDOE_MAX_JOBS_IN_FLIGHT): wait for one to finish",
                )
        if max_bytes is not None:
            (used,) = db.execute(
                "SELECT COALESCE(SUM(LENGTH(i.request) + COALESCE(LENGTH(i.result), 0) "
                "+ COALESCE(LENGTH(i.error), 0)), 0) FROM jobs j JOIN items i "
                "ON i.job_id = j.id WHERE j.owner = ?",
                (owner,),
            ).fetchone()
            if used + new_bytes > max_bytes:
                raise QuotaExceeded(
                    "bytes",
                    f"your stored jobs hold {used} bytes; this one would pass the "
                    f"{max_bytes}-byte quota (CALDOE_MAX_STORED_BYTES): delete finished jobs "
                    "with DELETE /v1/jobs/{id}?purge=true",
                )

    @staticmethod
    def _existing(db: sqlite3.Connection, owner: str, key: str | None, digest: str) -> str | None:
        """The job this owner already submitted with this idempotency key (same body)."""
        row = db.execute(
            "SELECT id, body_hash FROM jobs WHERE owner = ? AND idempotency_key = ?",
            (owner, key),
        ).fetchone()
        if row is None:
            return None
        if row[1] is not None and row[1] != digest:
            raise IdempotencyConflict(
                "this Idempotency-Key was used for a different batch; use a new key for a new batch"
            )
        return str(row[0])

    # -- reading ---------------------------------------------------------------------------

    _JOB_SQL = """
        SELECT j.id, j.owner, j.created, j.cancelled, j.total,
               SUM(i.state = 'queued'), SUM(i.state = 'running'),
               SUM(i.state = 'done'), SUM(i.state = 'failed')
        FROM jobs j LEFT JOIN items i ON i.job_id = j.id
    """

    @staticmethod
    def _job(row: tuple[Any, ...]) -> JobRow:
        return JobRow(
            id=row[0],
            owner=row[1],
            created=row[2],
            cancelled=bool(row[3]),
            total=row[4],
            queued=row[5] or 0,
            running=row[6] or 0,
            done=row[7] or 0,
            failed=row[8] or 0,
        )

    def get_job(self, *, owner: str, job_id: str) -> JobRow | None:
        """The job if it exists and belongs to ``owner``."""
        with self._connect() as db:
            row = db.execute(
                self._JOB_SQL + " WHERE j.id = ? AND j.owner = ? GROUP BY j.id", (job_id, owner)
            ).fetchone()
        return self._job(row) if row else None

    def list_jobs(
        self, *, owner: str, limit: int = 100, offset: int = 0
    ) -> tuple[list[JobRow], int]:
        with self._connect() as db:
            rows = db.execute(
                self._JOB_SQL + " WHERE j.owner = ? GROUP BY j.id "
                "ORDER BY j.created DESC LIMIT ? OFFSET ?",
                (owner, limit, offset),
            ).fetchall()
            count = db.execute("SELECT COUNT(*) FROM jobs WHERE owner = ?", (owner,)).fetchone()
        return [self._job(r) for r in rows], int(count[0])

    def results(self, *, job_id: str, after: int = -1, limit: int | None = None) -> Iterator[str]:
        """Finished items with an index above ``after`` as JSON lines, in item order, read
        ``PAGE`` at a time (memory does not grow with the job); at most ``limit``."""
        left = limit
        while left is None or left > 0:
            page = PAGE if left is None else min(PAGE, left)
            with self._connect() as db:
                rows = db.execute(
                    "SELECT idx, client_id, action, state, result, error FROM items "
                    "WHERE job_id = ? AND idx > ? AND state IN ('done', 'failed', 'cancelled') "
                    "ORDER BY idx LIMIT ?",
                    (job_id, after, page),
                ).fetchall()
            for idx, client_id, action, state, result, error in rows:
                yield result_line(
                    index=idx,
                    client_id=client_id,
                    action=action,
                    status=state,
                    result=result,
                    error=error,
                )
            if len(rows) < page:
                return
            after = int(rows[-1][0])
            if left is not None:
                left -= len(rows)

    # -- lifetime --------------------------------------------------------------------------

    def purge(self, *, older_than_s: float, now: float | None = None) -> int:
        """Delete finished (or cancelled) jobs whose last item finished more than
        ``older_than_s`` ago, with their items, and give the pages back; returns how many."""
        cutoff = (now if now is not None else time.time()) - older_than_s
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            ids = [
                r[0]
                for r in db.execute(
                    "SELECT j.id FROM jobs j LEFT JOIN items i ON i.job_id = j.id "
                    "GROUP BY j.id HAVING SUM(i.state IN ('queued', 'running')) = 0 "
                    "AND COALESCE(MAX(i.finished), j.created) < ?",
                    (cutoff,),
                )
            ]
            self._delete(db, ids)
            db.execute("COMMIT")
            if ids:
                db.executescript("PRAGMA incremental_vacuum;")  # execute() frees one page
        return len(ids)

    def delete_job(self, *, owner: str, job_id: str) -> bool:
        """Remove a job and its results for good (cancelling what still runs)."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            row = db.execute(
                "SELECT id FROM jobs WHERE id = ? AND owner = ?", (job_id, owner)
            ).fetchone()
            if row:
                self._delete(db, [job_id])
            db.execute("COMMIT")
            if row:
                db.executescript("PRAGMA incremental_vacuum;")  # execute() frees one page
        return row is not None

    @staticmethod
    def _delete(db: sqlite3.Connection, ids: list[str]) -> None:
        for k in range(0, len(ids), PAGE):
            chunk = ids[k : k + PAGE]
            marks = ",".join("?" * len(chunk))
            db.execute(f"DELETE FROM items WHERE job_id IN ({marks})", chunk)
            db.execute(f"DELETE FROM jobs WHERE id IN ({marks})", chunk)

    # -- cancelling ------------------------------------------------------------------------

    def cancel_job(self, *, owner: str, job_id: str) -> bool:
        with self._connect() as db:
            cur = db.execute(
                "UPDATE jobs SET cancelled = 1 WHERE id = ? AND owner = ?", (job_id, owner)
            )
            if cur.rowcount == 0:
                return False
            db.execute(
                "UPDATE items SET state = 'cancelled', finished = ? WHERE job_id = ? "
                "AND state IN ('queued', 'running')",
                (time.time(), job_id),
            )
        return True

    # -- dispatching -----------------------------------------------------------------------

    def recover(self) -> int:
        """Requeue items left ``running`` by a dead dispatcher; fail repeat offenders."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            db.execute(
                "UPDATE items SET state = 'failed', finished = ?, error = ? "
                "WHERE state = 'running' AND attempts >= ?",
                (
                    time.time(),
                    json.dumps(
                        {
                            "type": "worker_crash",
                            "message": f"the item stopped its worker {MAX_ATTEMPTS} times",
                        }
                    ),
                    MAX_ATTEMPTS,
                ),
            )
            n = db.execute("UPDATE items SET state = 'queued' WHERE state = 'running'").rowcount
            db.execute("COMMIT")
        return int(n)

    def claim(self, n: int = 1) -> list[Claimed]:
        """Atomically take up to ``n`` queued items, oldest first."""
        with self._connect() as db:
            rows = db.execute(
                "UPDATE items SET state = 'running', attempts = attempts + 1 "
                "WHERE rowid IN (SELECT rowid FROM items WHERE state = 'queued' "
                "ORDER BY rowid LIMIT ?) "
                "RETURNING job_id, idx, client_id, action, request",
                (n,),
            ).fetchall()
        return [Claimed(*r) for r in rows]

    def requeue(self, *, job_id: str, idx: int) -> bool:
        """Put a running item back in the queue (its executor lost it before it had an
        answer); its ``attempts`` keep counting.  ``False`` if it was not running."""
        with self._connect() as db:
            cur = db.execute(
                "UPDATE items SET state = 'queued', progress = NULL "
                "WHERE job_id = ? AND idx = ? AND state = 'running'",
                (job_id, idx),
            )
        return cur.rowcount == 1

    def heartbeat(self, key: str, value: dict[str, Any]) -> None:
        """Record a service-wide state (the dispatcher's, for health), stamped now."""
        with self._connect() as db:
            db.execute(
                "INSERT INTO service (key, value, updated) VALUES (?, ?, ?) ON CONFLICT (key) "
                "DO UPDATE SET value = excluded.value, updated = excluded.updated",
                (key, json.dumps(value), time.time()),
            )

    def service_state(self, key: str) -> tuple[dict[str, Any], float] | None:
        """The state recorded under ``key`` and its age in seconds (``None`` if never)."""
        with self._connect() as db:
            row = db.execute("SELECT value, updated FROM service WHERE key = ?", (key,)).fetchone()
        if row is None:
            return None
        return json.loads(row[0]), max(time.time() - float(row[1]), 0.0)

    def finish(self, *, job_id: str, idx: int, ok: bool, payload: str) -> bool:
        """Record an item's result (JSON text) once; ``False`` if it was not running."""
        column = "result" if ok else "error"
        with self._connect() as db:
            cur = db.execute(
                f"UPDATE items SET state = ?, {column} = ?, finished = ? "
                "WHERE job_id = ? AND idx = ? AND state = 'running'",
                ("done" if ok else "failed", payload, time.time(), job_id, idx),
            )
        return cur.rowcount == 1

    def set_progress(self, *, job_id: str, idx: int, progress: dict[str, Any]) -> None:
        """Record how far a running item has got (its multistart's starts)."""
        with self._connect() as db:
            db.execute(
                "UPDATE items SET progress = ? WHERE job_id = ? AND idx = ? AND state = 'running'",
                (json.dumps(progress), job_id, idx),
            )

    def running_progress(self, *, job_id: str) -> list[dict[str, Any]]:
        """The progress of the job's running items, in item order."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT idx, client_id, progress FROM items WHERE job_id = ? "
                "AND state = 'running' AND progress IS NOT NULL ORDER BY idx",
                (job_id,),
            ).fetchall()
        return [{"index": i, "id": c, **json.loads(p)} for i, c, p in rows]

    def finished_at(self, *, job_id: str) -> dict[int, float]:
        """When each finished item was finished (for tests and diagnostics)."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT idx, finished FROM items WHERE job_id = ? AND finished IS NOT NULL",
                (job_id,),
            ).fetchall()
        return {int(i): float(t) for i, t in rows}


class DispatchLock:
    """An exclusive lock on the store: the one process holding it runs the queue."""

    def __init__(self, store_path: Path) -> None:
        self.path = Path(str(store_path) + ".dispatch.lock")
        self._fh: Any = None

    def acquire(self) -> bool:
        fh = open(self.path, "a+")  # noqa: SIM115 - held for the process's lifetime
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            return False
        self._fh = fh
        return True

    def release(self) -> None:
        if self._fh is not None:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None
