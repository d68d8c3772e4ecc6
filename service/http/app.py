"""The FastAPI application: ``create_app(settings)`` builds a fresh one (no globals).

Errors (one body, :mod:`service.http.refusal`): refused input is 422 with a sentence in
``detail`` and the field paths in ``errors`` (``{loc, msg, type}``), an unknown route 404,
a missing or wrong API key 401, a body over the limit 413, too many concurrent optimize
requests 429, a job store that cannot be written 503.
"""

from __future__ import annotations

import gc
import json
import logging
import os
import threading
import uuid
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from typing import Any

import anyio
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

import caldoe
from caldoe.service import actions, logs
from caldoe.service.config import Settings
from caldoe.service.http import booleans, pages, stopping
from caldoe.service.http.refusal import error_body, from_pydantic, refused
from caldoe.service.http.routes import figures, health, jobs, studies
from caldoe.service.jobs import warm
from caldoe.service.jobs.dispatcher import Dispatcher
from caldoe.service.jobs.executors import SolvePool, make_executor
from caldoe.service.jobs.orphan import watch_serve_parent
from caldoe.service.jobs.store import JobStore, StoreError
from caldoe.service.logs import AccessLog

log = logging.getLogger("caldoe")


async def _send_json(
    send: Any, status: int, content: dict[str, Any], headers: tuple[tuple[bytes, bytes], ...] = ()
) -> None:
    """A whole JSON response over raw ASGI (for the middlewares below)."""
    body = json.dumps(content).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class RequireKey:
    """Pure ASGI middleware: with API keys set, a request without a valid one gets 401
    before anything reads its body (FastAPI parses a JSON body before any dependency)."""

    def __init__(
        self,
        app: Any,
        settings: Settings,
        public: frozenset[str],
        public_prefixes: tuple[str, ...] = (),
    ) -> None:
        self.app = app
        self.settings = settings
        self.public = public
        self.public_prefixes = public_prefixes

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        path = scope.get("path", "")
        if (
            scope["type"] == "http"
            and path not in self.public
            and not path.startswith(self.public_prefixes)
        ):
            from fastapi import HTTPException

            from caldoe.service.http.deps import authenticate

            headers = {
                k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]
            }
            try:
                authenticate(self.settings, headers.get("x-api-key"), headers.get("authorization"))
            except HTTPException as exc:
                await _send_json(
                    send,
                    exc.status_code,
                    error_body(exc.detail),
                    ((b"www-authenticate", b"Bearer"),),
                )
                return
        await self.app(scope, receive, send)


class CatchAll:
    """Pure ASGI middleware: an unexpected error becomes a JSON 500 with an error id.

    The traceback goes to the server's log only.  Unlike an exception handler (after which
    Starlette re-raises, and the server drops the connection), the error ends here, so the
    response is complete and the client's connection stays usable.
    """

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking_send(message: Any) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception as exc:  # noqa: BLE001 - the one place unknown errors end
            error_id = uuid.uuid4().hex[:12]
            log.error(
                "internal error %s on %s %s",
                error_id,
                scope.get("method"),
                scope.get("path"),
                exc_info=exc,
            )
            if started:  # too late for a status: end the body so the framing stays valid
                await send({"type": "http.response.body", "body": b"", "more_body": False})
                return
            await _send_json(
                send,
                500,
                {
                    **error_body(
                        f"an internal error occurred (error id {error_id}); "
                        "the server's log has the details"
                    ),
                    "error_id": error_id,
                },
            )


class BodyLimit:
    """Pure ASGI middleware: a body over ``max_bytes`` gets 413 before anything parses it.

    (Starlette's ``BaseHTTPMiddleware`` costs about a millisecond a request; this costs
    nothing on requests within the limit.)
    """

    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or ())
        length = headers.get(b"content-length")
        if length is not None:
            try:
                too_big = int(length) > self.max_bytes
            except ValueError:
                await _send_json(send, 400, error_body("bad Content-Length header"))
                return
            if too_big:
                await _send_json(send, 413, error_body(self._message()))
                return
            await self.app(scope, receive, send)
            return
        # no Content-Length (a chunked body): read it here, up to the limit, then replay it
        chunks: list[bytes] = []
        seen = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                await self.app(scope, _replay([], message, receive), send)
                return
            body = message.get("body", b"")
            seen += len(body)
            if seen > self.max_bytes:
                await _send_json(send, 413, error_body(self._message()))
                return
            chunks.append(body)
            if not message.get("more_body", False):
                break
        await self.app(scope, _replay(chunks, None, receive), send)

    def _message(self) -> str:
        return f"the request body is larger than {self.max_bytes} bytes (CALDOE_MAX_BODY_BYTES)"


#: Most fields one JSON object of a body may have: no request's object has a hundred (the
#: largest maps name a robot's parameters); a body of thousands of keys is refused before
#: pydantic lists an error for each.
MAX_OBJECT_KEYS = 1000


class _BodyRefused(Exception):
    """A JSON body refused as it is parsed: ``type``, ``msg`` and ``loc`` of its one error."""

    def __init__(self, kind: str, msg: str, loc: list[str | int] | None = None) -> None:
        self.kind = kind
        self.msg = msg
        self.loc = loc or ["body"]


def _checked_object(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``object_pairs_hook``: an object of too many fields, or one naming a field twice
    (which JSON parsers read last-wins, silently), is refused."""
    if len(pairs) > MAX_OBJECT_KEYS:
        raise _BodyRefused(
            "too_many_keys",
            f"an object in the body has {len(pairs)} fields; a request's objects have at "
            f"most {MAX_OBJECT_KEYS} (unknown fields are refused)",
        )
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        twice = next(k for k, _ in pairs if k in seen or seen.add(k))  # type: ignore[func-returns-value]
        raise _BodyRefused(
            "duplicate_key",
            f"the field {twice!r} is given twice in one object; give each field once",
        )
    return out


def check_json_body(body: bytes, path: str = "") -> None:
    """Refuse (:class:`_BodyRefused`) what a JSON body must not be, before the route's
    parser sees it: invalid UTF-8, nesting deeper than the parser recurses, an integer of
    thousands of digits, an object of too many or twice-named fields.  Malformed JSON is
    left to the route's parser, which names the character."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _BodyRefused(
            "invalid_utf8",
            f"the body is not UTF-8 text (byte {exc.start} is {body[exc.start : exc.start + 1]!r}"
            "): send JSON encoded as UTF-8",
        ) from exc
    try:
        parsed = json.loads(text, object_pairs_hook=_checked_object)
    except _BodyRefused:
        raise
    except RecursionError as exc:  # the C parser's own depth limit (about 1,000)
        raise _BodyRefused(
            "too_deep",
            "the body nests objects and arrays about a thousand deep; a request nests a "
            "dozen levels",
        ) from exc
    except ValueError as exc:
        if "digits" in str(exc):  # int('9' * 5000): beyond Python's 4300-digit limit
            raise _BodyRefused(
                "number_too_long",
                "a number in the body has thousands of digits; write it with an exponent "
                "(1e300) or give a number in its field's range",
            ) from exc
        # any other malformed JSON: the route's parser says where, in its words
        return
    if "true" in text or "false" in text:
        schema = booleans.request_schema(path)
        found = booleans.booleans_for_numbers(parsed, schema) if schema else []
        if found:
            raise _BodyRefused(
                "number_expected", "must be a number, got a boolean (true or false)", found[0]
            )


class KeyLimit:
    """Pure ASGI middleware: a JSON body is checked as it is parsed (:func:`check_json_body`:
    invalid UTF-8, deep nesting, huge integers, too many or duplicate fields) and refused
    (422, naming the body and the rule) in a fraction of a second, instead of one error per
    unknown field, a last-wins field or a 400 that names nothing.  Inside
    :class:`BodyLimit`, so the body read here is bounded; a large body is checked in the
    thread pool, off the event loop."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        chunks: list[bytes] = []
        while True:
            message = await receive()
            if message["type"] != "http.request":
                await self.app(scope, _replay([], message, receive), send)
                return
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        path = scope.get("path", "")
        try:
            if len(body) > 65536:
                await anyio.to_thread.run_sync(check_json_body, body, path)
            else:
                check_json_body(body, path)
        except _BodyRefused as exc:
            await _send_json(
                send, 422, error_body([{"loc": exc.loc, "msg": exc.msg, "type": exc.kind}])
            )
            return
        await self.app(scope, _replay([body], None, receive), send)


def _replay(chunks: list[bytes], first: Any, receive: Any) -> Any:
    """An ASGI ``receive`` that gives the body read so far as one message, then defers."""
    pending = (
        [first]
        if first is not None
        else [{"type": "http.request", "body": b"".join(chunks), "more_body": False}]
    )

    async def replayed() -> Any:
        if pending:
            return pending.pop()
        return await receive()

    return replayed


def _leaf_routes(routes: Any) -> Iterator[Any]:
    """The app's routes, an included router's own routes (FastAPI keeps them behind the
    router it included) in their place."""
    for route in routes:
        inner = getattr(getattr(route, "original_router", None), "routes", None)
        if inner is not None:
            yield from _leaf_routes(inner)
        else:
            yield route


def allowed_methods(app: FastAPI, scope: Any) -> list[str]:
    """Every method some route serves at the request's path (Starlette's 405 names only
    the first route matched, so ``OPTIONS /v1/jobs`` said ``Allow: POST``, not GET)."""
    from starlette.routing import Match

    methods: set[str] = set()
    for route in _leaf_routes(app.router.routes):
        route_methods = getattr(route, "methods", None)
        if route_methods and route.matches(scope)[0] != Match.NONE:
            methods |= set(route_methods)
    return sorted(methods)


def field_errors(errors: Any) -> list[dict[str, Any]]:
    """pydantic/FastAPI errors as ``{loc, msg, type}`` with body field paths."""
    out, fields = [], []
    for e in errors:
        loc = list(e.get("loc", ()))
        if e.get("type") == "json_invalid":
            at = loc[-1] if loc else "?"
            error = e.get("ctx", {}).get("error", e.get("msg", ""))
            out.append(
                {
                    "loc": ["body"],
                    "msg": f"malformed JSON ({error}) at character {at}",
                    "type": "json_invalid",
                }
            )
            continue
        if loc and loc[0] == "body":
            loc = loc[1:]
        fields.append({**e, "loc": loc})
    return out + from_pydantic(fields)  # at once: a union's members merge, the list is capped


#: pydantic's types of an error about the whole body (not a JSON object at all).
_WHOLE_BODY = {"model_attributes_type", "model_type", "dict_type", "missing"}


def whole_body_message(request: Request, body: Any) -> str:
    """What is wrong with a body that is not a JSON object, in the user's terms."""
    ctype = request.headers.get("content-type", "")
    if body in (None, b"", ""):
        return "the request body is empty: send the request as a JSON object"
    if not ctype.split(";")[0].strip().lower().endswith("json"):
        given = f"it is {ctype!r}" if ctype else "it is missing"
        return f"send the body as JSON with the header 'Content-Type: application/json' ({given})"
    if isinstance(body, list):
        if request.url.path.rstrip("/").endswith("/jobs"):
            return 'the body is a JSON array; a batch is an object: {"requests": [...]}'
        return (
            "the request body is a JSON array; send one request as a JSON object "
            '(several requests go to POST /v1/jobs as {"requests": [...]})'
        )
    kind = {str: "a string", bool: "a boolean", int: "a number", float: "a number"}.get(
        type(body), "not an object"
    )
    return f"the request body must be a JSON object ({{...}}), not {kind}"


#: Error answers declared on the operations they can come from: (status, description).
_ERRORS = {
    400: "The Content-Length header is not a number",
    401: "No valid API key (X-API-Key or Authorization: Bearer)",
    404: "No such job of this key",
    413: "The body is larger than CALDOE_MAX_BODY_BYTES, or the job has too many items",
    429: "Every solver slot is busy, or the key has too many jobs in flight (see Retry-After)",
    500: "An internal error, with an error id to report",
    503: "The job store or the solver pool is not available now (see Retry-After)",
    504: "A synchronous request ran past the time limit with no partial answer to give",
}


def _openapi(app: FastAPI, settings: Settings) -> dict[str, Any]:
    """The OpenAPI document: the one error body on every status an operation can answer
    (a 422's field paths in its errors), the API-key schemes only when keys are configured (else no
    operation needs a key), and the results stream's line schema."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi
        from pydantic.json_schema import models_json_schema

        from caldoe.schemas.jobs import ResultLine
        from caldoe.schemas.responses import ErrorBody

        schema = get_openapi(
            title=app.title,
            version=app.version,
            summary=app.summary,
            description=app.description,
            routes=app.routes,
        )
        components = schema.setdefault("components", {})
        _, defs = models_json_schema(
            [(m, "validation") for m in (ErrorBody, ResultLine)],
            ref_template="#/components/schemas/{model}",
        )
        components.setdefault("schemas", {}).update(defs.get("$defs", {}))
        components["schemas"].pop("HTTPValidationError", None)
        components["schemas"].pop("ValidationError", None)
        if settings.auth_enabled:
            components["securitySchemes"] = {
                "APIKey": {"type": "apiKey", "in": "header", "name": "X-API-Key"},
                "Bearer": {"type": "http", "scheme": "bearer"},
            }
        for path, ops in schema.get("paths", {}).items():
            for method, op in ops.items():
                _declare_errors(path, method, op, settings.auth_enabled)
        results = schema["paths"]["/v1/jobs/{job_id}/results"]["get"]["responses"]["200"]
        # a line's result is one of the studies' answers (the pydantic model keeps a dict:
        # the service stores answers already validated)
        from caldoe.schemas import RESPONSE_MODELS

        answers = ["AnalyzeResponse", "OptimizeResponse"] + sorted(
            {m.__name__ for m in RESPONSE_MODELS.values()}
        )
        known = components["schemas"]
        line = known["ResultLine"]["properties"]
        line["result"] = {
            "anyOf": [{"$ref": f"#/components/schemas/{n}"} for n in answers if n in known]
            + [{"type": "null"}],
            "description": line["result"].get("description", ""),
        }
        # OpenAPI 3.1 has no per-line schema (3.2's itemSchema): the schema is a line's
        results["content"] = {
            "application/x-ndjson": {"schema": {"$ref": "#/components/schemas/ResultLine"}}
        }
        app.openapi_schema = schema
    return app.openapi_schema


def _declare_errors(path: str, method: str, op: dict[str, Any], keyed: bool) -> None:
    """The error answers of one operation, each with its body's schema."""
    responses = op.setdefault("responses", {})
    statuses = [500]
    if path != "/v1/health":
        statuses += [422]
        if keyed:
            statuses.append(401)
            op["security"] = [{"APIKey": []}, {"Bearer": []}]
    if method in ("post", "put", "patch"):
        statuses += [400, 413]
    if path.startswith("/v1/jobs/{job_id}"):
        statuses.append(404)
    if path.startswith(("/v1/studies/", "/v1/figures/")) and method == "post":
        statuses += [429, 503, 504]
    elif path == "/v1/jobs" and method == "post":
        statuses += [429, 503]
    for status in sorted(set(statuses)):
        description = (
            "Refused input: each field's path and the rule it breaks, in errors"
            if status == 422
            else _ERRORS[status]
        )
        entry = responses.setdefault(str(status), {})
        # a route's own description stays; FastAPI's generic 422 one is replaced
        if entry.get("description", "Validation Error") == "Validation Error":
            entry["description"] = description
        entry["content"] = {
            "application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}
        }


def _docs_public(settings: Settings) -> bool:
    """Docs are public without keys, and with keys only when CALDOE_DOCS_PUBLIC says so."""
    return settings.docs_public or not settings.auth_enabled


def app_from_env() -> FastAPI:
    """The app configured from ``CALDOE_*`` variables (uvicorn's factory for its workers)."""
    logs.configure()
    return create_app(Settings())


def create_app(settings: Settings | None = None, *, dispatch: bool = True) -> FastAPI:
    """Build the app; ``dispatch=False`` serves the API without running batch items."""
    settings = settings or Settings()
    store = JobStore(settings.db_path)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Long-lived objects (modules, CasADi functions) out of the collector's way: fewer,
        # shorter collection pauses in the request path.
        gc.collect()
        gc.freeze()
        gc.set_threshold(20_000, 20, 20)
        watch_serve_parent()  # an HTTP worker of a killed `caldoe serve` shuts down
        app.state.solve_pool.warm()
        app.state.light_pool.warm()
        warming = warm.start_in_background() if settings.warm and settings.compile_nlp else None
        if app.state.dispatcher is not None:
            app.state.dispatcher.start()
        unhook = stopping.on_stop(
            lambda at: (app.state.solve_pool.stop_by(at), app.state.light_pool.stop_by(at))
        )
        log.info(
            "started caldoe %s (pid %d): job store %s, %s executor, %d solver slots",
            caldoe.__version__,
            os.getpid(),
            settings.db_path,
            "dask" if settings.dask_scheduler else "local",
            settings.max_concurrent_solves,
        )
        yield
        unhook()
        log.info("stopping (pid %d)", os.getpid())
        if app.state.dispatcher is not None:
            app.state.dispatcher.stop()
        app.state.solve_pool.close()
        app.state.light_pool.close()
        warm.stop(warming)
        log.info("stopped (pid %d)", os.getpid())

    app = FastAPI(
        title="caldoe",
        version=caldoe.__version__,
        summary="Experiment design for robot-calibration metrology",
        description="Predict and minimise the estimation errors of a calibration set-up. "
        "Lengths in mm, angles in degrees, resolutions in arc-seconds.",
        lifespan=lifespan,
        docs_url=None,  # served offline by caldoe.service.http.pages
        redoc_url=None,
        openapi_url=None,  # served by pages too, off the event loop
    )
    pages.mount(app)
    app.state.settings = settings
    app.state.store = store
    app.state.dispatcher = (
        Dispatcher(
            store,
            lambda: make_executor(
                workers=settings.workers,
                time_limit_s=settings.request_time_limit_s,
                compiled=settings.compile_nlp,
                dask=settings.dask_scheduler,
                memory_mb=settings.worker_memory_mb,
                max_work=settings.max_work,
            ),
            settings.poll_interval_s,
            retention_s=settings.job_retention_days * 86400.0,
        )
        if dispatch
        else None
    )
    building = threading.Lock()  # concurrent first callers wait for one build

    def openapi() -> dict[str, Any]:
        with building:
            return _openapi(app, settings)

    app.openapi = openapi  # type: ignore[method-assign]

    def operation_id(route: Any) -> str:  # reads well in a generated client
        return str(route.name)  # analyze_precalibration, submit_job, ...

    app.include_router(health.router, generate_unique_id_function=operation_id)
    app.state.solve_pool, app.state.light_pool = (
        SolvePool(
            slots,
            settings.request_time_limit_s,
            compiled=settings.compile_nlp,
            memory_mb=settings.worker_memory_mb,
            max_work=settings.max_work,
        )
        for slots in (settings.max_concurrent_solves, settings.max_concurrent_light)
    )
    app.include_router(studies.make_router(), generate_unique_id_function=operation_id)
    app.include_router(jobs.router, generate_unique_id_function=operation_id)
    app.include_router(figures.router, generate_unique_id_function=operation_id)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = field_errors(exc.errors())
        path = request.url.path.split("/")  # "", "v1", "studies", study, action
        for e in errors:
            if e["loc"] == ["body"] and e["type"] in _WHOLE_BODY:
                e["msg"] = whole_body_message(request, exc.body)
                e["type"] = "body_not_an_object"
            elif e["loc"] == ["study"] and e["type"] == "literal_error" and len(path) > 3:
                e["msg"] = (
                    f"this is the {path[3]} study's route: leave 'study' out of the body, "
                    f"or make it '{path[3]}'"
                )
        return refused(errors)

    @app.exception_handler(actions.RequestError)
    async def _refused(request: Request, exc: actions.RequestError) -> JSONResponse:
        return refused(exc.errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        headers = dict(getattr(exc, "headers", None) or {})
        allowed = allowed_methods(app, request.scope) if exc.status_code == 405 else []
        if allowed:  # every method of the path, not the first route's
            headers["Allow"] = ", ".join(allowed)
        return JSONResponse(
            status_code=exc.status_code, content=error_body(exc.detail), headers=headers or None
        )

    @app.exception_handler(StoreError)
    async def _store(request: Request, exc: StoreError) -> JSONResponse:
        log.error("%s", exc)
        return JSONResponse(
            status_code=503,
            content=error_body("the job store is not available; retry later"),
            headers={"Retry-After": "2"},
        )

    app.add_middleware(KeyLimit)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    if settings.auth_enabled:
        public = {"/v1/health"} | pages.PAGE_PATHS
        prefixes = pages.PAGE_PREFIXES
        if _docs_public(settings):
            public |= pages.DOCS_PATHS
            prefixes += pages.DOCS_PREFIXES
        app.add_middleware(
            RequireKey, settings=settings, public=frozenset(public), public_prefixes=prefixes
        )
    app.add_middleware(CatchAll)
    app.add_middleware(AccessLog)  # outermost: it logs every answer, a 500 and a 401 too
    return app
