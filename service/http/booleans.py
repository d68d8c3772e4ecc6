"""A JSON ``true`` or ``false`` where the request's schema wants a number is refused
(pydantic's lax mode reads ``false`` as 0.0, so ``"coverage": false`` was a number).

The body, already parsed, is walked beside the route's request JSON Schema (the one the
OpenAPI document publishes): ``$ref``, ``anyOf``/``oneOf`` (a discriminated union by its
tag), ``properties``, ``additionalProperties``, ``items`` and ``prefixItems``.  A boolean
is refused where every branch of the schema there is a number and none a boolean.  Only
bodies that contain a ``true`` or ``false`` token are walked at all.
"""

from __future__ import annotations

import functools
from typing import Any

_NUMBER = {"number", "integer"}


def _types(schema: dict[str, Any]) -> set[str]:
    t = schema.get("type")
    if isinstance(t, list):
        return set(t)
    return {t} if isinstance(t, str) else set()


class _Walker:
    def __init__(self, root: dict[str, Any]) -> None:
        self.defs = root.get("$defs", {})
        self.found: list[list[str | int]] = []

    def resolve(self, schema: dict[str, Any]) -> dict[str, Any]:
        while "$ref" in schema:
            schema = self.defs.get(schema["$ref"].rsplit("/", 1)[-1], {})
        return schema

    def branches(self, schema: dict[str, Any], value: Any) -> list[dict[str, Any]]:
        schema = self.resolve(schema)
        union = schema.get("anyOf") or schema.get("oneOf")
        if not union:
            return [schema]
        tag = (schema.get("discriminator") or {}).get("propertyName")
        if tag and isinstance(value, dict):
            mapping = schema["discriminator"].get("mapping") or {}
            chosen = mapping.get(value.get(tag))
            return self.branches({"$ref": chosen}, value) if chosen else []
        out: list[dict[str, Any]] = []
        for b in union:
            out += self.branches(b, value)
        return out

    def walk(self, value: Any, schema: dict[str, Any], path: list[str | int]) -> None:
        options = self.branches(schema, value)
        if not options:
            return
        if isinstance(value, bool):
            kinds = [_types(o) for o in options]
            if all(k and k <= _NUMBER for k in kinds):
                self.found.append(path)
            return
        if isinstance(value, dict):
            objects = [o for o in options if "properties" in o or "additionalProperties" in o]
            fits = [o for o in objects if set(value) <= set(o.get("properties", {}))] or objects
            if len(fits) != 1:  # ambiguous: the union's own validation decides
                return
            props = fits[0].get("properties", {})
            extra = fits[0].get("additionalProperties")
            for key, item in value.items():
                sub = props.get(key, extra if isinstance(extra, dict) else None)
                if sub is not None:
                    self.walk(item, sub, [*path, key])
        elif isinstance(value, list):
            arrays = [o for o in options if "items" in o or "prefixItems" in o]
            if len(arrays) != 1:
                return
            prefix, items = arrays[0].get("prefixItems", []), arrays[0].get("items")
            for i, item in enumerate(value):
                sub = prefix[i] if i < len(prefix) else items
                if isinstance(sub, dict):
                    self.walk(item, sub, [*path, i])


def booleans_for_numbers(body: Any, schema: dict[str, Any]) -> list[list[str | int]]:
    """The paths in ``body`` where a boolean stands for a number of ``schema``."""
    w = _Walker(schema)
    w.walk(body, schema, [])
    return w.found


@functools.lru_cache(maxsize=64)
def request_schema(path: str) -> dict[str, Any] | None:
    """The request JSON Schema of a POST route, by its path (``None``: no body schema)."""
    from caldoe.schemas import REQUEST_MODELS
    from caldoe.schemas.jobs import JobCreate

    parts = path.strip("/").split("/")
    if parts[:2] == ["v1", "jobs"] and len(parts) == 2:
        return JobCreate.model_json_schema()
    if len(parts) == 4 and parts[:2] == ["v1", "studies"] and parts[2] in REQUEST_MODELS:
        return REQUEST_MODELS[parts[2]].model_json_schema()
    return None
