"""Running a batch file without a server: the local pool or a Dask cluster."""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable, Collection, Sequence
from typing import Any

from pydantic import BaseModel

from schemas.jobs import JobCreate
from service.executors import Executor
from service.lines import result_line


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


def run_local(
    items: Sequence[tuple[str | None, str, str]],
    executor: Executor,
    on_line: Callable[[str, bool], Any],
    *,
    skip: Collection[int] = (),
    stop: threading.Event | None = None,
) -> None:
    """Run every item on the executor's slots; ``on_line(line, ok)`` as each finishes.

    Items whose index is in ``skip`` (finished by an earlier run) are not run again.  Once
    ``stop`` is set, no item starts and no line is written for an item still running (its
    worker may have been stopped under it: that is no answer of the item's own).
    """
    stop = stop or threading.Event()
    todo: queue.Queue[int] = queue.Queue()
    for i in range(len(items)):
        if i not in skip:
            todo.put(i)
    lock = threading.Lock()

    def slot(k: int) -> None:
        while not stop.is_set():
            try:
                i = todo.get_nowait()
            except queue.Empty:
                return
            cid, action, req = items[i]
            ok, payload = executor.run(k, action, req)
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
                on_line(line, ok)

    threads = [threading.Thread(target=slot, args=(k,), daemon=True) for k in range(executor.slots)]
    for t in threads:
        t.start()
    try:
        for t in threads:
            t.join()
    except KeyboardInterrupt:
        stop.set()
        raise
