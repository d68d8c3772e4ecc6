"""The one error body of every error answer: ``{"detail": str, "errors": [...]}``.

``detail`` is always a sentence; a refused request (422) also lists each field in
``errors`` as ``{loc, msg, type}`` (``loc`` the path in the body, or ``["query", name]`` /
``["header", name]``), which other statuses leave empty.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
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


#: A field name quoted in a rule: 'baseline' in "give exactly one of 'baseline' or ...".
_QUOTED = re.compile(r"'([A-Za-z_][A-Za-z0-9_]*)'")


def from_pydantic(errors: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """pydantic's errors as ``{loc, msg, type}`` in the user's terms.

    pydantic's "Value error, " prefix is dropped.  A rule of the whole request (a model
    validator, whose ``loc`` is empty) is given once for every field its message quotes,
    so that a form can show it beside each of them ("give exactly one of 'baseline' or
    'precalibration'" names both); a rule that quotes none is at ``["body"]``.  The
    offending input is not echoed: it may be a NaN, which JSON cannot carry.
    """
    out: list[dict[str, Any]] = []
    for e in errors:
        loc = list(e.get("loc", ()))
        kind = str(e.get("type", ""))
        msg = str(e.get("msg", ""))
        if kind == "value_error" and msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        elif kind == "union_tag_not_found":  # a batch item without its study
            msg = "name the item's study in 'study' (GET /v1/studies lists them)"
            loc = [*loc, "study"]
        if not loc:
            named = list(dict.fromkeys(_QUOTED.findall(msg))) if kind == "value_error" else []
            out += [{"loc": [n], "msg": msg, "type": kind} for n in named]
            if named:
                continue
            loc = ["body"]
        out.append({"loc": loc, "msg": msg, "type": kind})
    return out


def refused(errors: Sequence[Mapping[str, Any]]) -> JSONResponse:
    """A 422 answer naming every refused field."""
    return JSONResponse(status_code=422, content=error_body([dict(e) for e in errors]))


def error_body(detail: Any) -> dict[str, Any]:
    """The body of an error answer from an exception's ``detail`` (a sentence, or a list of
    field errors)."""
    if isinstance(detail, list):
        return {"detail": summary(detail), "errors": detail}
    return {"detail": str(detail), "errors": []}
