"""The JSON line of one finished batch item (server results and ``caldoe batch --out``)."""

from __future__ import annotations

import json


def result_line(
    *,
    index: int,
    client_id: str | None,
    action: str,
    status: str,
    result: str | None,
    error: str | None,
) -> str:
    """``{"id", "index", "action", "status", "result", "error"}`` with the response and error
    documents spliced in as they were stored (already JSON)."""
    head = json.dumps({"id": client_id, "index": index, "action": action, "status": status})
    return f'{head[:-1]}, "result": {result or "null"}, "error": {error or "null"}}}'
