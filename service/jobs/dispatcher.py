"""Runs queued batch items from the store on an executor, one thread per slot.

Only the process that holds the store's dispatch lock dispatches (so several uvicorn
workers may share one store); on taking the lock it requeues what a dead predecessor left
running.  Each result is written back as soon as it is computed.  The lock holder also
purges finished jobs past the retention, at start and then every ``purge_interval_s``.

The executor's slots may change while it runs (a Dask cluster's live thread count, 0
while its scheduler is away): a thread per slot is started as slots appear, and a slot
beyond the current count claims nothing.  An item the executor lost (``ItemLost``) goes
back to the queue.  Every ``heartbeat_s`` the lock holder records the executor's state in
the store, so that any HTTP process answers health for the whole service.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable

from caldoe.service.jobs.executors import Executor, ItemLost, ProgressFn, start_slot_threads
from caldoe.service.jobs.store import DispatchLock, JobStore, StoreError

log = logging.getLogger("caldoe.dispatcher")

#: The store key of the dispatcher's heartbeat.
HEARTBEAT = "dispatcher"


class Dispatcher:
    def __init__(
        self,
        store: JobStore,
        executor_factory: Callable[[], Executor],
        poll_interval_s: float = 0.05,
        retention_s: float | None = None,
        purge_interval_s: float = 3600.0,
        heartbeat_s: float = 1.0,
    ) -> None:
        self.store = store
        self._retention_s = retention_s
        self._purge_interval_s = purge_interval_s
        self._factory = executor_factory
        self._poll = poll_interval_s
        self._heartbeat_s = heartbeat_s
        self._stop = threading.Event()
        self._lock = DispatchLock(store.path)
        self._threads: list[threading.Thread] = []
        self._executor: Executor | None = None
        self.active = False
        #: Why the job store refuses writes now (a full disk, I/O errors), or None: what
        #: health reports as ``degraded``; cleared by the next write that goes through.
        self.store_problem: str | None = None
        self._unstored = 0  # results waiting in memory for the store to take them

    def start(self) -> None:
        t = threading.Thread(target=self._acquire_then_run, name="caldoe-dispatch", daemon=True)
        t.start()
        self._threads.append(t)

    def _acquire_then_run(self) -> None:
        while not self._stop.is_set():
            if self._lock.acquire():
                break
            self._stop.wait(1.0)
        else:
            return
        requeued = self.store.recover()
        if requeued:
            log.warning("requeued %d items left running by a stopped service", requeued)
        if self._retention_s is not None:
            t = threading.Thread(target=self._purge, name="caldoe-purge", daemon=True)
            t.start()
            self._threads.append(t)
        delay = 1.0
        while not self._stop.is_set():
            try:
                self._executor = self._factory()
                break
            except Exception as exc:  # noqa: BLE001 - a bad executor must not kill dispatching
                log.error("cannot start the executor: %s; retrying in %.0f s", exc, delay)
                self._stop.wait(delay)
                delay = min(2 * delay, 30.0)
        else:
            return
        self.active = True
        self._supervise()

    def _supervise(self) -> None:
        """Start a thread per slot as slots appear, and beat the heart."""
        assert self._executor is not None
        slots: list[threading.Thread] = []
        while not self._stop.is_set():
            self._threads += start_slot_threads(
                slots, self._executor.slots, self._slot, "caldoe-slot"
            )
            try:
                self.store.heartbeat(HEARTBEAT, {**self._executor.state(), "pid": os.getpid()})
                if not self._unstored:
                    self.store_problem = None
            except StoreError as exc:
                self.store_problem = f"the job store refuses writes: {exc}"
                log.warning("cannot record the dispatcher's heartbeat: %s", exc)
            self._stop.wait(self._heartbeat_s)

    def _purge(self) -> None:
        assert self._retention_s is not None
        while not self._stop.is_set():
            try:
                n = self.store.purge(older_than_s=self._retention_s)
                if n:
                    log.info("purged %d finished jobs older than the retention", n)
            except StoreError as exc:
                log.error("cannot purge old jobs: %s", exc)
            self._stop.wait(self._purge_interval_s)

    def _progress_of(self, job_id: str, idx: int) -> ProgressFn:
        def record(done: int, planned: int, best: float | None, elapsed: float) -> None:
            try:
                self.store.set_progress(
                    job_id=job_id,
                    idx=idx,
                    progress={
                        "start": done,
                        "starts": planned,
                        "best_objective": best,
                        "elapsed_s": round(elapsed, 3),
                    },
                )
            except StoreError as exc:  # progress is a courtesy: the item goes on
                log.warning("cannot record the progress of %s/%d: %s", job_id, idx, exc)

        return record

    def _slot(self, slot: int) -> None:
        assert self._executor is not None
        while not self._stop.is_set():
            if slot >= self._executor.slots:  # the cluster shrank, or is away
                self._stop.wait(max(self._poll, 0.2))
                continue
            try:
                claimed = self.store.claim(1)
            except StoreError as exc:
                self.store_problem = f"the job store refuses writes: {exc}"
                log.error("cannot claim items: %s", exc)
                self._stop.wait(1.0)
                continue
            if not claimed:
                self._stop.wait(self._poll)
                continue
            item = claimed[0]
            try:
                ok, payload = self._executor.run(
                    slot, item.action, item.request, self._progress_of(item.job_id, item.idx)
                )
            except ItemLost as exc:
                log.warning("requeued %s/%d: %s", item.job_id, item.idx, exc)
                try:
                    self.store.requeue(job_id=item.job_id, idx=item.idx)
                except StoreError as store_exc:  # recover() requeues it at the next start
                    log.error("cannot requeue %s/%d: %s", item.job_id, item.idx, store_exc)
                self._stop.wait(0.5)
                continue
            if self._stop.is_set():
                return  # shutting down: the item stays running and is requeued next start
            self._store_result(item.job_id, item.idx, ok, payload)

    #: How long the wait between two tries to store a result grows to, seconds.
    STORE_RETRY_MAX_S = 5.0

    def _store_result(self, job_id: str, idx: int, ok: bool, payload: str) -> None:
        """Store an item's result, trying again (with backoff, the result kept here) while
        the store refuses writes: a full disk freed later finishes the item without a
        restart.  Stopped first, the item stays running and is requeued at the next start."""
        delay = 0.2
        waiting = False
        while True:
            try:
                self.store.finish(job_id=job_id, idx=idx, ok=ok, payload=payload)
            except StoreError as exc:
                if not waiting:
                    waiting = True
                    self._unstored += 1
                self.store_problem = f"the job store refuses writes: {exc}"
                log.error(
                    "cannot store the result of %s/%d: %s; trying again in %.1f s",
                    job_id,
                    idx,
                    exc,
                    delay,
                )
                if self._stop.wait(delay):
                    self._unstored -= 1
                    return
                delay = min(2 * delay, self.STORE_RETRY_MAX_S)
                continue
            if waiting:
                self._unstored -= 1
            if self.store_problem is not None:
                log.info("the job store accepts writes again: stored %s/%d", job_id, idx)
            self.store_problem = None
            return

    def stop(self) -> None:
        self._stop.set()
        # the executor first: a slot waiting on a long item is freed at once (the item
        # stays running in the store and is requeued at the next start), so the stop
        # takes no item's remaining time
        if self._executor is not None:
            self._executor.close()
        for t in self._threads:
            t.join(timeout=10)
        if self.active:  # health says at once that nothing dispatches any more
            try:
                self.store.heartbeat(HEARTBEAT, {"stopped": True, "pid": os.getpid()})
            except StoreError as exc:
                log.warning("cannot record the dispatcher's stop: %s", exc)
        self._lock.release()
        self.active = False
