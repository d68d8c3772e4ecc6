"""One batch item, run in whatever process an executor chooses.

:func:`run_item` never raises: refused requests and unexpected failures come back as an
error document, so a bad item fails alone and the job goes on.
"""

from __future__ import annotations

import json
import traceback
from typing import Any

from service import actions


def run_item(
    action: str, request_json: str, time_limit_s: float | None, compiled: bool = False
) -> tuple[bool, str]:
    """Run ``action`` on a request; returns ``(ok, JSON text)`` of the response or error."""
    try:
        data: Any = json.loads(request_json)
        response = actions.run(data, action, time_limit_s, compiled=compiled)
    except actions.RequestError as exc:
        return False, json.dumps(
            {"type": "invalid_request", "message": str(exc), "errors": exc.errors}
        )
    except Exception as exc:  # noqa: BLE001 - a bug in one item must not stop the job
        return False, json.dumps(
            {"type": "internal_error", "message": repr(exc), "trace": traceback.format_exc(limit=5)}
        )
    return True, response.model_dump_json()


def error_json(kind: str, message: str) -> str:
    return json.dumps({"type": kind, "message": message})
