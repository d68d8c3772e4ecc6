"""The service's log: one line per request, and the start-up and shutdown lines.

``caldoe serve`` (and each of its HTTP worker processes) calls :func:`configure` once;
the lines go to standard error, as ``2026-12-15 19:20:20 caldoe.access INFO POST
/v1/jobs 202 3.1 ms job=8c1e...``.  A request's job id is the one in its path
(``/v1/jobs/{id}``...) or in its answer's ``Location`` header (a submitted job).
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Any

access = logging.getLogger("caldoe.access")

_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"

#: Control characters (C0, DEL and C1: a newline, ESC of an ANSI sequence, CSI) as their
#: escapes: a request's path or field logged raw could forge a line or recolour a terminal.
_CONTROLS = {c: f"\\x{c:02x}" for c in (*range(0x20), *range(0x7F, 0xA0))} | {
    0x0A: "\\n",
    0x0D: "\\r",
    0x09: "\\t",
}


def escape_controls(text: str) -> str:
    """``text`` with every control character written as its escape (``\\n``, ``\\x1b``)."""
    return text.translate(_CONTROLS)


class SafeFormatter(logging.Formatter):
    """A formatter whose message (what a request can put in a line) has its control
    characters escaped, so every log line is one line the server wrote; a traceback the
    server appends keeps its own newlines."""

    def formatMessage(self, record: logging.LogRecord) -> str:  # noqa: N802 - logging's name
        record.message = escape_controls(record.message)
        return super().formatMessage(record)


def configure(level: int = logging.INFO) -> None:
    """Send the ``caldoe`` loggers' lines to standard error (once per process)."""
    root = logging.getLogger("caldoe")
    if any(getattr(h, "_caldoe", False) for h in root.handlers):
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(SafeFormatter(_FORMAT, "%Y-%m-%d %H:%M:%S"))
    handler._caldoe = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level)


def job_id_of(path: str, headers: list[tuple[bytes, bytes]]) -> str | None:
    """The job a request is about: ``/v1/jobs/{id}``'s id, or its answer's Location."""
    parts = path.strip("/").split("/")
    if len(parts) >= 3 and parts[:2] == ["v1", "jobs"]:
        return parts[2]
    for key, value in headers:
        if key.lower() == b"location":
            where = value.decode("latin-1").strip("/").split("/")
            if len(where) >= 3 and where[:2] == ["v1", "jobs"]:
                return where[2]
    return None


class AccessLog:
    """Pure ASGI middleware: one INFO line per HTTP request, after its answer is sent:
    method, path, status, duration and the job id where there is one."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        # the request's arrival, before its body is read and parsed: a time limit counts
        # from here (request.state.arrived)
        scope.setdefault("state", {})["arrived"] = time.monotonic()
        seen: dict[str, Any] = {"status": 500, "headers": []}

        async def sending(message: Any) -> None:
            if message["type"] == "http.response.start":
                seen["status"] = message["status"]
                seen["headers"] = list(message.get("headers") or ())
            await send(message)

        try:
            await self.app(scope, receive, sending)
        finally:
            path = scope.get("path", "")
            job = job_id_of(path, seen["headers"])
            access.info(
                "%s %s %d %.1f ms%s",
                scope.get("method", "?"),
                path,
                seen["status"],
                1000.0 * (time.perf_counter() - start),
                f" job={job}" if job else "",
            )
