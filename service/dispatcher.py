"""Runs queued batch items from the store on an executor, one thread per slot.

Only the process that holds the store's dispatch lock dispatches (so several uvicorn
workers may share one store); on taking the lock it requeues what a dead predecessor left
running.  Each result is written back as soon as it is computed.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from service.executors import Executor
from service.store import DispatchLock, JobStore, StoreError

log = logging.getLogger("caldoe.dispatcher")


class Dispatcher:
    def __init__(
        self,
        store: JobStore,
        executor_factory: Callable[[], Executor],
        poll_interval_s: float = 0.05,
    ) -> None:
        self.store = store
        self._factory = executor_factory
        self._poll = poll_interval_s
        self._stop = threading.Event()
        self._lock = DispatchLock(store.path)
        self._threads: list[threading.Thread] = []
        self._executor: Executor | None = None
        self.active = False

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
        self._executor = self._factory()
        self.active = True
        for slot in range(self._executor.slots):
            t = threading.Thread(
                target=self._slot, args=(slot,), name=f"caldoe-slot-{slot}", daemon=True
            )
            t.start()
            self._threads.append(t)

    def _slot(self, slot: int) -> None:
        assert self._executor is not None
        while not self._stop.is_set():
            try:
                claimed = self.store.claim(1)
            except StoreError as exc:
                log.error("cannot claim items: %s", exc)
                self._stop.wait(1.0)
                continue
            if not claimed:
                self._stop.wait(self._poll)
                continue
            item = claimed[0]
            ok, payload = self._executor.run(slot, item.action, item.request)
            if self._stop.is_set():
                return  # shutting down: the item stays running and is requeued next start
            try:
                self.store.finish(job_id=item.job_id, idx=item.idx, ok=ok, payload=payload)
            except StoreError as exc:
                log.error("cannot store the result of %s/%d: %s", item.job_id, item.idx, exc)

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=10)
        if self._executor is not None:
            self._executor.close()
        self._lock.release()
        self.active = False
