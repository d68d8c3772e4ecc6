"""The one error body of every error answer: ``{"detail": str, "errors": [...]}``.

``detail`` is always a sentence; a refused request (422) also lists each field in
``errors`` as ``{loc, msg, type}`` (``loc`` the path in the body, or ``["query", name]`` /
``["header", name]``), which other statuses leave empty.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from fastapi.responses import JSONResponse

#: Fields named in a 422's ``detail`` sentence (all of them are in ``errors``).
_NAMED = 3


def summary(errors: Sequence[Mapping[str, Any]]) -> str:
    """One sentence for a list of field errors: 'setup.r1: must be ... (and 2 more)'."""
    if not errors:
        return "the request was refused"
    parts = [
        f"{'.'.join(str(x) for x in e.get('loc', ())) or 'body'}: {e.get('msg', '')}"
        for e in errors[:_NAMED]
    ]
    more = f" (and {len(errors) - _NAMED} more)" if len(errors) > _NAMED else ""
    return "refused: " + "; ".join(parts) + more


def refused(errors: Sequence[Mapping[str, Any]]) -> JSONResponse:
    """A 422 answer naming every refused field."""
    return JSONResponse(status_code=422, content=error_body([dict(e) for e in errors]))


def error_body(detail: Any) -> dict[str, Any]:
    """The body of an error answer from an exception's ``detail`` (a sentence, or a list of
    field errors)."""
    if isinstance(detail, list):
        return {"detail": summary(detail), "errors": detail}
    return {"detail": str(detail), "errors": []}
