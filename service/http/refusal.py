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
    parts = [_sentence(e) for e in errors[:_NAMED]]
    more = f" (and {len(errors) - _NAMED} more)" if len(errors) > _NAMED else ""
    return "refused: " + "; ".join(parts) + more


def _sentence(e: Mapping[str, Any]) -> str:
    """'instrument.length_accuracy_mm must be >= 0, got -0.1' (a rule that is not a
    predicate keeps a colon: 'setup: give exactly one of ...')."""
    where = ".".join(str(x) for x in e.get("loc", ())) or "body"
    msg = str(e.get("msg", ""))
    joint = " " if msg.startswith(("must ", "is ", "has ", "needs ")) else ": "
    return where + joint + msg


#: A field name quoted in a rule: 'baseline' in "give exactly one of 'baseline' or ...".
_QUOTED = re.compile(r"'([A-Za-z_][A-Za-z0-9_]*)'")

#: Most field errors one answer lists; the rest are counted in a last entry (a body of
#: 200,000 unknown keys is refused with a small answer).
MAX_LISTED = 50

#: pydantic's names for the members of a union, as they stand in an error's ``loc``.
_TYPE_WORDS = {"int", "float", "str", "bool", "none", "list", "dict", "tuple", "decimal"}
#: A model's class name as a union member's label: CamelCase of two words or more.
_MODEL_NAME = re.compile(r"^[A-Z][a-z0-9]+(?:[A-Z][a-z0-9]*)+$")
#: Error types that say the input was of another type than the member wanted.
_MISMATCH = re.compile(r"(_type|_parsing|^model_attributes_type|^is_instance_of)$")


def _is_tag(part: object) -> bool:
    """Whether a ``loc`` part is a union member's label, not a field name or an index."""
    if not isinstance(part, str):
        return False
    if _MODEL_NAME.match(part):  # a model member (RobotSpec): fields are snake_case/symbols
        return True
    return part in _TYPE_WORDS or not part.replace("_", "a").isalnum()


def _member(tag: str) -> str:
    """What a union member takes, in words ('constrained-float' -> 'a number')."""
    head = tag.split("[", 1)[0].replace("constrained-", "")
    return {
        "float": "a number",
        "int": "a whole number",
        "str": "a text",
        "bool": "true or false",
        "list": "a list",
        "tuple": "a list",
        "dict": "an object",
        "none": "null",
    }.get(head, "an object")


def given(value: object) -> str:
    """The value a user gave, short enough for a sentence (NaN included, as JSON cannot)."""
    if isinstance(value, bool) or value is None:
        return {True: "true", False: "false", None: "null"}[value]
    if isinstance(value, int | float):
        return f"{value:g}" if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return repr(value if len(value) <= 40 else value[:37] + "...")
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list | tuple):
        return "a list"
    return type(value).__name__


def _rule(kind: str, msg: str, ctx: Mapping[str, Any]) -> str:
    """The rule an error states, in the user's words."""

    def c(key: str) -> str:
        return given(ctx.get(key))

    rules = {
        "greater_than_equal": lambda: f"must be >= {c('ge')}",
        "greater_than": lambda: f"must be > {c('gt')}",
        "less_than_equal": lambda: f"must be <= {c('le')}",
        "less_than": lambda: f"must be < {c('lt')}",
        "multiple_of": lambda: f"must be a multiple of {c('multiple_of')}",
        "finite_number": lambda: "must be a finite number",
        "missing": lambda: "is required",
        "extra_forbidden": lambda: "is not a field here (a misspelt name?)",
        "literal_error": lambda: f"must be one of {ctx.get('expected', '')}",
        "enum": lambda: f"must be one of {ctx.get('expected', '')}",
        "too_short": lambda: f"must have at least {ctx.get('min_length')} items",
        "too_long": lambda: f"must have at most {ctx.get('max_length')} items",
        "string_too_short": lambda: f"must have at least {ctx.get('min_length')} characters",
        "string_too_long": lambda: f"must have at most {ctx.get('max_length')} characters",
        "float_parsing": lambda: "must be a number",
        "float_type": lambda: "must be a number",
        "int_parsing": lambda: "must be a whole number",
        "int_type": lambda: "must be a whole number",
        "int_from_float": lambda: "must be a whole number",
        "bool_parsing": lambda: "must be true or false",
        "bool_type": lambda: "must be true or false",
        "string_type": lambda: "must be a text",
        "list_type": lambda: "must be a list",
        "tuple_type": lambda: "must be a list",
        "dict_type": lambda: "must be an object ({...})",
        "model_type": lambda: "must be an object ({...})",
        "model_attributes_type": lambda: "must be an object ({...})",
        "json_invalid": lambda: msg,
    }
    if kind in rules:
        return rules[kind]()
    if kind == "value_error" and msg.startswith("Value error, "):
        return msg[len("Value error, ") :]
    return msg[:1].lower() + msg[1:]


def _mismatch(e: Mapping[str, Any]) -> bool:
    """Whether a union member's error says only that the input is not of its kind: a type
    error, or a name list (``literal_error``) given an object or a list (a robot given by
    its links is no preset's name: its links' own errors are the ones to tell)."""
    kind = str(e.get("type", ""))
    if kind in ("literal_error", "enum"):
        return isinstance(e.get("input"), dict | list)
    return bool(_MISMATCH.search(kind))


def _merge_unions(errors: list[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """One error per field of a union (``float | dict``): the member that took the input's
    type states its rule; when none did, one error says which types the field takes."""
    out: list[Mapping[str, Any]] = []
    groups: dict[tuple[Any, ...], list[tuple[str, Mapping[str, Any]]]] = {}
    for e in errors:
        loc = tuple(e.get("loc", ()))
        at = next((i for i, part in enumerate(loc) if _is_tag(part)), None)
        if at is None:
            out.append(e)
            continue
        key = loc[:at]
        if key not in groups:
            groups[key] = []
            out.append({"loc": key, "_union": groups[key]})
        groups[key].append((str(loc[at]), {**e, "loc": key + loc[at + 1 :]}))
    merged: list[Mapping[str, Any]] = []
    for e in out:
        members = e.get("_union")
        if members is None:
            merged.append(e)
            continue
        fitting = [m for _, m in members if not _mismatch(m)]
        if fitting:
            merged += _merge_unions(fitting)
            continue
        kinds = " or ".join(dict.fromkeys(_member(tag) for tag, _ in members))
        first = members[0][1]
        merged.append(
            {
                "loc": e["loc"],
                "type": "union_type",
                "msg": f"must be {kinds}",
                "input": first.get("input"),
                "_words": True,
            }
        )
    return merged


def from_pydantic(errors: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """pydantic's errors as ``{loc, msg, type}`` in the user's terms: ``msg`` states the
    rule and the value given ("must be >= 0, got -0.1"), never a pydantic type name.

    A union's members' errors become one (:func:`_merge_unions`).  A rule of the whole
    request (a model validator, whose ``loc`` is empty) is given once for every field its
    message quotes, so that a form can show it beside each of them ("give exactly one of
    'baseline' or 'precalibration'" names both); a rule that quotes none is at
    ``["body"]``.  At most :data:`MAX_LISTED` are listed, then one entry counts the rest.
    """
    listed = []
    more = 0
    for e in errors:
        if len(listed) >= 4 * MAX_LISTED:  # enough to merge unions over; count the rest
            more += 1
            continue
        listed.append(e)
    out: list[dict[str, Any]] = []
    for e in _merge_unions(listed):
        loc = list(e.get("loc", ()))
        kind = str(e.get("type", ""))
        msg = str(e.get("msg", ""))
        if not e.get("_words"):
            msg = _rule(kind, msg, e.get("ctx") or {})
        if kind == "union_tag_not_found":  # a batch item without its study
            msg = "name the item's study in 'study' (GET /v1/studies lists them)"
            loc = [*loc, "study"]
        elif "input" in e and kind not in ("missing", "extra_forbidden", "value_error") and loc:
            msg = f"{msg}, got {given(e['input'])}"
        if not loc:
            named = list(dict.fromkeys(_QUOTED.findall(msg))) if kind == "value_error" else []
            out += [{"loc": [n], "msg": msg, "type": kind} for n in named]
            if named:
                continue
            loc = ["body"]
        out.append({"loc": loc, "msg": msg, "type": kind})
    if len(out) > MAX_LISTED or more:
        more += len(out) - MAX_LISTED if len(out) > MAX_LISTED else 0
        out = out[:MAX_LISTED]
        out.append(
            {
                "loc": ["body"],
                "msg": f"and {more} more errors not listed",
                "type": "too_many_errors",
            }
        )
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
