from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool

import caldoe
from caldoe.schemas.responses import ExecutorState, Health
from caldoe.service.jobs.dispatcher import HEARTBEAT
from caldoe.service.jobs.store import JobStore, StoreError

#: A dispatcher heartbeat older than this (seconds) says nothing about the service now.
STALE_S = 5.0

router = APIRouter(prefix="/v1", tags=["health"])


@router.get(
    "/health",
    summary="Liveness and configuration summary (no key needed)",
    name="health",
    response_model=Health,
)
async def health(request: Request) -> Health:
    settings = request.app.state.settings
    seen = await run_in_threadpool(_dispatcher_report, request.app.state.store)
    pools = (request.app.state.solve_pool, request.app.state.light_pool)
    dispatcher = getattr(request.app.state, "dispatcher", None)
    problem = getattr(dispatcher, "store_problem", None)
    return Health(
        status="degraded" if problem else "ok",
        reason=problem,
        version=caldoe.__version__,
        auth=settings.auth_enabled,
        executor="dask" if settings.dask_scheduler else "local",
        dispatching=seen.status in ("connected", "disconnected"),
        executor_state=seen,
        workers_ready=sum(p.ready() for p in pools),
        workers_total=sum(p.slots for p in pools),
    )


def _dispatcher_report(store: JobStore) -> ExecutorState:
    """The dispatcher's last heartbeat in the store, whichever process holds the lock."""
    try:
        got = store.service_state(HEARTBEAT)
    except StoreError:
        got = None
    if got is None:
        return ExecutorState(status="unknown", workers=0, slots=0, age_s=None)
    state, age = got
    if state.get("stopped"):
        status = "stopped"
    elif age > STALE_S:
        status = "unknown"
    else:
        status = "connected" if state.get("connected") else "disconnected"
    return ExecutorState(
        status=status,
        workers=int(state.get("workers", 0)),
        slots=int(state.get("slots", 0)),
        error=str(state.get("error", "")),
        age_s=round(age, 3),
    )
