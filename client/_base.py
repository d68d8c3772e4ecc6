"""What the sync and async clients share: building requests and reading answers."""

from __future__ import annotations

import uuid
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

import httpx
from pydantic import BaseModel

from caldoe.client.errors import TransportError, error_for

M = TypeVar("M", bound=BaseModel)

DEFAULT_TIMEOUT = httpx.Timeout(120.0, connect=10.0)
RETRY_STATUSES = frozenset({503})
TRANSPORT_ERRORS = (httpx.TransportError,)


def as_dict(request: BaseModel | Mapping[str, Any]) -> dict[str, Any]:
    """A request model or mapping as JSON-ready data."""
    if isinstance(request, BaseModel):
        data = request.model_dump(mode="json", exclude_unset=True)
        data.update(request.model_dump(mode="json", include={"study"}))
        return data
    return dict(request)


def study_path(request: dict[str, Any], action: str) -> str:
    study = request.get("study")
    if not isinstance(study, str):
        raise ValueError("the request needs a 'study' name")
    return f"/v1/studies/{study}/{action}"


def batch_body(requests: Iterable[BaseModel | Mapping[str, Any]]) -> dict[str, Any]:
    return {"requests": [as_dict(r) for r in requests]}


class Config:
    """Connection settings shared by :class:`~client.Client` and the async one."""

    def __init__(self, base_url: str, api_key: str | None, retries: int, backoff_s: float) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self.retries = retries
        self.backoff_s = backoff_s

    def headers(self, extra: Mapping[str, str] | None = None) -> dict[str, str]:
        h = {"Accept": "application/json"}
        if self.api_key:
            h["X-API-Key"] = self.api_key
        h.update(extra or {})
        return h

    def delay(self, attempt: int) -> float:
        return float(self.backoff_s * 2**attempt)


def new_idempotency_key() -> str:
    return uuid.uuid4().hex


def should_retry(response: httpx.Response | None, attempt: int, cfg: Config) -> bool:
    if attempt >= cfg.retries:
        return False
    return response is None or response.status_code in RETRY_STATUSES


def check(response: httpx.Response) -> httpx.Response:
    """Raise the typed error of an error status, with the server's detail."""
    if response.status_code < 400:
        return response
    try:
        body = response.json()
        # a refused request's fields are in "errors" (a server before that put them in
        # "detail" as a list, which is read the same way)
        detail = body.get("errors") or body.get("detail", response.text)
    except (ValueError, AttributeError):
        detail = response.text
    raise error_for(response.status_code, detail)


def parse(response: httpx.Response, model: type[M]) -> M:
    return model.model_validate_json(check(response).content)


def transport_error(exc: Exception, url: str) -> TransportError:
    return TransportError(f"cannot reach {url}: {exc}")
