"""One batch item, run in whatever process an executor chooses.

:func:`run_item` never raises: refused requests and unexpected failures come back as an
error document, so a bad item fails alone and the job goes on.  An unexpected failure is
logged here, with its traceback and an error id; the document carries only the id, so no
server path reaches a client or a batch line.
"""

from __future__ import annotations

import base64
import json
import logging
import uuid
from typing import Any

from caldoe.optim.errors import TimeLimitReached
from caldoe.service import actions
from caldoe.service.problems import LONGER

log = logging.getLogger("caldoe.worker")


def run_item(
    action: str,
    request_json: str,
    time_limit_s: float | None,
    compiled: bool = False,
    max_work: float | None = None,
    progress: actions.Progress | None = None,
) -> tuple[bool, str]:
    """Run ``action`` on a request; returns ``(ok, JSON text)`` of the response or error.
    ``progress`` hears of each start of an optimize's multistart."""
    try:
        data: Any = json.loads(request_json)
        if action == FIGURE:
            return True, _figure(data, time_limit_s, max_work)
        response = actions.run(
            data, action, time_limit_s, compiled=compiled, max_work=max_work, on_start=progress
        )
        return True, response.model_dump_json()
    except actions.RequestError as exc:
        return False, json.dumps(
            {"type": "invalid_request", "message": str(exc), "errors": exc.errors}
        )
    except TimeLimitReached as exc:
        message = f"the request ran past its time limit ({exc}) and was stopped; {LONGER}"
        return False, json.dumps(
            {
                "type": "time_limit",
                "message": message,
                "errors": [
                    {
                        "loc": exc.field.split(".") if exc.field else [],
                        "msg": message,
                        "type": "time_limit",
                    }
                ],
            }
        )
    except (MemoryError, RuntimeError) as exc:
        if not isinstance(exc, MemoryError) and "bad_alloc" not in str(exc):
            return _internal_error(action)  # a RuntimeError of another kind is a bug
        # numpy's MemoryError, or CasADi's std::bad_alloc (a RuntimeError) under the cap
        return False, error_json(
            "memory_limit",
            "the request needed more memory than a worker may use (CALDOE_WORKER_MEMORY_MB); "
            "make it smaller (fewer samples, candidates or targets)",
        )
    except Exception:  # noqa: BLE001 - a bug in one item must not stop the job
        return _internal_error(action)


def _internal_error(action: str) -> tuple[bool, str]:
    """The error document of an unexpected failure (logged here with its traceback)."""
    error_id = uuid.uuid4().hex[:12]
    log.exception("internal error %s in a %s item", error_id, action)
    return False, json.dumps(
        {
            "type": "internal_error",
            "message": f"an internal error occurred (error id {error_id}); "
            "the server's log has the details",
            "error_id": error_id,
        }
    )


#: The action of a figure item: ``{"body", "kind", "format", "action", "saved"}``, where
#: ``body`` is a request (run with ``action``, or the kind's default) or a saved answer
#: (``saved``: it must be one), drawn as ``format`` (svg, png, or json: the plan's geometry).
FIGURE = "figure"


def _figure(item: dict[str, Any], time_limit_s: float | None, max_work: float | None) -> str:
    """A figure item's ``{"media_type", "body"}`` (the body base64-encoded).  The body is
    checked here, in the worker, not in the HTTP process: a saved answer may be large."""
    from caldoe.schemas.responses import AnalyzeResponse
    from caldoe.service.report import figures, plots

    kind, fmt, body = item["kind"], item["format"], item["body"]
    if item.get("saved") and figures.saved_answer(body) is None:
        raise figures.refused("body", "not a caldoe answer: post what a study route answered")
    answer = figures.answer_for(body, kind, item.get("action"), time_limit_s, max_work)
    if fmt == "json" and (kind != "plan" or not isinstance(answer, AnalyzeResponse)):
        raise figures.refused("format", "json is the plan of an analyze or optimize answer")
    if fmt == "json":
        content, media = json.dumps(plots.plan_geometry(answer)).encode(), "application/json"
    elif kind == "report" or fmt == "html":
        content, media = figures.report(answer, fmt), figures.media_type("html")
    else:
        content, media = figures.draw(answer, kind, fmt), figures.media_type(fmt)
    return json.dumps({"media_type": media, "body": base64.b64encode(content).decode("ascii")})


def figure_content(payload: str) -> tuple[bytes, str]:
    """A figure item's answer as ``(content, media type)``."""
    doc = json.loads(payload)
    return base64.b64decode(doc["body"]), str(doc["media_type"])


def error_json(kind: str, message: str) -> str:
    return json.dumps({"type": kind, "message": message})
