"""Request work in worker processes, never in the HTTP process: the routes' one way to run
an analysis, a sweep, a design or a figure.

Two pools of single-threaded worker processes, each with the time limit and memory cap of
a request (``CALDOE_REQUEST_TIME_LIMIT_S``, ``CALDOE_WORKER_MEMORY_MB``):

- the **solve pool** (``CALDOE_MAX_CONCURRENT_SOLVES``) for designs, Monte Carlo checks
  and the searching studies: a free slot at once, or 429;
- the **light pool** (``CALDOE_MAX_CONCURRENT_LIGHT``) for plain analyses, batched sweeps
  and figures, milliseconds each as a rule: a request waits up to :data:`LIGHT_WAIT_S`
  for a slot before its 429, and one that turns out long (a 100 x 100 sweep) is stopped
  at the limit like any other.

So the event loop only parses, routes and answers: ``/v1/health`` never waits on a
request, and no request's memory lands in the HTTP process.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
import uuid
from typing import Any

from fastapi import HTTPException, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel

from caldoe.service.http.refusal import error_body, refused
from caldoe.service.jobs.executors import SolvePool
from caldoe.service.jobs.worker import FIGURE, figure_content

log = logging.getLogger("caldoe")

#: How long a light request waits for a free worker before its 429 (seconds).
LIGHT_WAIT_S = 2.0

#: HTTP status of the failures a worker reports (``service.jobs.worker``) other than a refused
#: request, or work that outgrew the time limit at a loop sized by a field (both 422, naming
#: the field): one over the memory cap is 413, one whose solver would not stop and had to be
#: stopped 504.  ``cancelled``: the pool was closed under the item (the service is
#: stopping), so the client should retry, not report a fault.
_WORKER_STATUS = {
    "time_limit": 504,
    "memory_limit": 413,
    "cancelled": 503,
    "worker_starting": 503,
}


def worker_answer(ok: bool, payload: str) -> Response:
    """A worker's ``(ok, JSON text)`` as an HTTP answer (errors in the API's error shape)."""
    if ok:
        return Response(content=payload, media_type="application/json")
    err = json.loads(payload)
    kind = err.get("type")
    if kind == "invalid_request" or (kind == "time_limit" and err.get("errors")):
        return refused(err.get("errors", []))
    code = _WORKER_STATUS.get(kind, 500)
    message = err.get("message", "the request failed")
    error_id = err.get("error_id")
    if kind == "worker_crash":  # the worker died under the request (an OOM kill, a crash)
        code, error_id = 503, uuid.uuid4().hex[:12]
        log.error("a worker died under a request (error id %s): %s", error_id, message)
        message = f"{message} (error id {error_id}); retry shortly"
    content: dict[str, Any] = error_body(message)
    if error_id is not None:
        content["error_id"] = error_id
    headers = {"Retry-After": "5" if kind == "worker_starting" else "1"} if code == 503 else None
    return JSONResponse(status_code=code, content=content, headers=headers)


async def _slot(pool: SolvePool, wait_s: float) -> int | None:
    deadline = time.monotonic() + wait_s
    while True:
        slot = pool.try_acquire()
        if slot is not None or time.monotonic() >= deadline:
            return slot
        await asyncio.sleep(0.005)


async def _run(http: Request, light: bool, action: str, item_json: str) -> tuple[bool, str]:
    state = http.app.state
    # the limit counts from the request's arrival (stamped by the outermost middleware,
    # before the body was read and parsed): the parsing, the wait for a slot, the worker's
    # start, the solver's build and the work all come out of it
    arrived = getattr(http.state, "arrived", None)
    start = arrived if isinstance(arrived, float) else time.monotonic()
    deadline = start + state.settings.request_time_limit_s
    pool: SolvePool = state.light_pool if light else state.solve_pool
    slot = await _slot(pool, LIGHT_WAIT_S if light else 0.0)
    if slot is None:
        setting = "CALDOE_MAX_CONCURRENT_LIGHT" if light else "CALDOE_MAX_CONCURRENT_SOLVES"
        what = "light" if light else "heavy"
        raise HTTPException(
            status_code=status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"{pool.slots} {what} requests are being served ({setting}); retry "
            "shortly or submit a batch job",
            headers={"Retry-After": "1"},
        )
    try:
        return await run_in_threadpool(pool.run, slot, action, item_json, None, deadline)
    finally:
        pool.release(slot)


async def run_heavy(http: Request, action: str, request: BaseModel) -> Response:
    """Run ``action`` in the solve pool (429 at once when every slot is busy)."""
    return worker_answer(*await _run(http, False, action, request.model_dump_json()))


async def run_light(http: Request, action: str, request: BaseModel) -> Response:
    """Run ``action`` in the light pool (a short wait for a slot, then 429)."""
    return worker_answer(*await _run(http, True, action, request.model_dump_json()))


async def run_figure(
    http: Request,
    body_json: str | bytes,
    kind: str,
    fmt: str,
    action: str | None = None,
    *,
    saved: bool = False,
) -> Response:
    """Draw ``body_json`` (a request, run with ``action``, or a saved answer; with ``saved``
    it must be one) in the light pool.  The body goes in as the JSON text it came as: the
    HTTP process neither decodes nor checks it (the worker does both)."""
    text = body_json.decode() if isinstance(body_json, bytes) else body_json
    rest = json.dumps({"kind": kind, "format": fmt, "action": action, "saved": saved})
    item = '{"body": ' + text + ", " + rest[1:]
    ok, payload = await _run(http, True, FIGURE, item)
    if not ok:
        return worker_answer(ok, payload)
    content, media = figure_content(payload)
    return Response(content=content, media_type=media)
