"""Running a batch file without a server: the local pool or a Dask cluster."""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel

from caldoe.schemas.jobs import JobCreate
from caldoe.service.jobs.executors import Executor, ItemLost, start_slot_threads
from caldoe.service.jobs.lines import result_line


def request_of(item: BaseModel) -> dict[str, Any]:
    """A batch item's request as it is stored and run: what the user gave, less its client
    ``id`` and ``action``, with its ``study`` (a tag that ``exclude_unset`` could drop)."""
    body = item.model_dump(mode="json", exclude_unset=True, exclude={"id", "action"})
    body["study"] = item.study  # type: ignore[attr-defined]
    return body


def items_of(job: JobCreate) -> list[tuple[str | None, str, str]]:
    """``(client id, action, request JSON)`` of every item, as the server stores them."""
    return [
        (r.id, r.action, json.dumps(request_of(r)))  # type: ignore[attr-defined]
        for r in job.requests
    ]


@dataclass(frozen=True)
class Unfinished:
    """What a run left undone: item indices without a line, and why the last loss was."""

    missing: list[int]
    last_loss: str = ""


#: How long ``run_local`` waits for an executor with no slots (a Dask scheduler away)
#: before it gives up on the items left (seconds).
PATIENCE_S = 60.0


def run_local(
    items: Sequence[tuple[str | None, str, str]],
    executor: Executor,
    on_line: Callable[[str, bool], Any],
    *,
    skip: Collection[int] = (),
    stop: threading.Event | None = None,
    patience_s: float = PATIENCE_S,
) -> Unfinished:
    """Run every item on the executor's slots; ``on_line(line, ok)`` as each finishes.

    Items whose index is in ``skip`` (finished by an earlier run) are not run again.  Once
    ``stop`` is set, no item starts and no line is written for an item still running (its
    worker may have been stopped under it: that is no answer of the item's own).  An item
    the executor lost (:class:`ItemLost`: its Dask scheduler went away) goes back to the
    queue; threads start as the executor's slots appear.  When the executor has had no
    slot for ``patience_s``, the run gives up: the answer names the items left without a
    line (none when every item has one) and the last loss.
    """
    stop = stop or threading.Event()
    todo: queue.Queue[int] = queue.Queue()
    left = {i for i in range(len(items)) if i not in skip}
    for i in sorted(left):
        todo.put(i)
    lock = threading.Lock()
    reasons: list[str] = []

    def slot(k: int) -> None:
        while not stop.is_set():
            with lock:
                if not left:
                    return
            if k >= executor.slots:
                stop.wait(0.2)
                continue
            try:
                i = todo.get(timeout=0.2)
            except queue.Empty:
                continue
            cid, action, req = items[i]
            try:
                ok, payload = executor.run(k, action, req)
            except ItemLost as exc:
                reasons.append(str(exc))
                todo.put(i)
                stop.wait(0.5)
                continue
            if stop.is_set():
                return
            line = result_line(
                index=i,
                client_id=cid,
                action=action,
                status="done" if ok else "failed",
                result=payload if ok else None,
                error=None if ok else payload,
            )
            with lock:
                left.discard(i)
                on_line(line, ok)

    threads: list[threading.Thread] = []
    idle_since: float | None = None
    try:
        while True:
            with lock:
                if not left:
                    break
            start_slot_threads(threads, executor.slots, slot, "caldoe-batch-slot")
            if executor.slots == 0:
                idle_since = idle_since if idle_since is not None else time.monotonic()
                if time.monotonic() - idle_since > patience_s:
                    stop.set()
                    break
            else:
                idle_since = None
            if stop.wait(0.2):
                break
        for t in threads:
            t.join()
    except KeyboardInterrupt:
        stop.set()
        raise
    with lock:
        return Unfinished(sorted(left), reasons[-1] if reasons else "")
