"""The FastAPI application: ``create_app(settings)`` builds a fresh one (no globals).

Errors: refused input is 422 with field paths (``detail`` as a list of ``{loc, msg, type}``),
an unknown route 404, a missing or wrong API key 401, a body over the limit 413, too many
concurrent optimize requests 429, a job store that cannot be written 503.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from service import actions
from service.config import Settings
from service.dispatcher import Dispatcher
from service.executors import make_executor
from service.routes import health, jobs, studies
from service.store import JobStore, StoreError

log = logging.getLogger("caldoe")


def field_errors(errors: Any) -> list[dict[str, Any]]:
    """pydantic/FastAPI errors as ``{loc, msg, type}`` with body field paths.

    The offending input is not echoed: it may be a NaN, which JSON cannot carry.
    """
    out = []
    for e in errors:
        loc = list(e.get("loc", ()))
        kind = str(e.get("type", ""))
        msg = str(e.get("msg", ""))
        if kind == "json_invalid":
            at = loc[-1] if loc else "?"
            loc, msg = (
                ["body"],
                f"malformed JSON ({e.get('ctx', {}).get('error', msg)}) at character {at}",
            )
        elif loc and loc[0] == "body":
            loc = loc[1:]
        out.append({"loc": loc, "msg": msg, "type": kind})
    return out


def create_app(settings: Settings | None = None, *, dispatch: bool = True) -> FastAPI:
    """Build the app; ``dispatch=False`` serves the API without running batch items."""
    settings = settings or Settings()
    store = JobStore(settings.db_path)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if app.state.dispatcher is not None:
            app.state.dispatcher.start()
        yield
        if app.state.dispatcher is not None:
            app.state.dispatcher.stop()

    app = FastAPI(
        title="caldoe",
        version="0.1.0",
        summary="Experiment design for robot-calibration metrology",
        description="Predict and minimise the estimation errors of a calibration set-up. "
        "Lengths in mm, angles in degrees, resolutions in arc-seconds.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.store = store
    app.state.dispatcher = (
        Dispatcher(
            store,
            lambda: make_executor(
                workers=settings.workers,
                time_limit_s=settings.request_time_limit_s,
                dask=settings.dask_scheduler,
            ),
            settings.poll_interval_s,
        )
        if dispatch
        else None
    )
    app.include_router(health.router)
    app.state.solves = threading.BoundedSemaphore(settings.max_concurrent_solves)
    app.include_router(studies.make_router(app.state.solves, settings.max_concurrent_solves))
    app.include_router(jobs.router)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": field_errors(exc.errors())})

    @app.exception_handler(actions.RequestError)
    async def _refused(request: Request, exc: actions.RequestError) -> JSONResponse:
        return JSONResponse(status_code=422, content={"detail": exc.errors})

    @app.exception_handler(StoreError)
    async def _store(request: Request, exc: StoreError) -> JSONResponse:
        log.error("%s", exc)
        return JSONResponse(
            status_code=503,
            content={"detail": "the job store is not available; retry later"},
            headers={"Retry-After": "2"},
        )

    @app.middleware("http")
    async def _limit_body(request: Request, call_next: Callable[[Request], Awaitable[Any]]) -> Any:
        length = request.headers.get("content-length")
        too_big = JSONResponse(
            status_code=413,
            content={
                "detail": f"the request body is "
                f"larger than {settings.max_body_bytes} bytes "
                "(CALDOE_MAX_BODY_BYTES)"
            },
        )
        if length is not None:
            try:
                if int(length) > settings.max_body_bytes:
                    return too_big
            except ValueError:
                return JSONResponse(status_code=400, content={"detail": "bad Content-Length"})
        elif request.method in ("POST", "PUT", "PATCH"):
            body = b""
            async for chunk in request.stream():
                body += chunk
                if len(body) > settings.max_body_bytes:
                    return too_big

            async def receive() -> dict[str, Any]:
                return {"type": "http.request", "body": body, "more_body": False}

            request = Request(request.scope, receive)
        return await call_next(request)

    return app
