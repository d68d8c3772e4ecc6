"""What the sync and async clients share: building requests and reading answers."""

from __future__ import annotations

import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import httpx
from pydantic import BaseModel

from caldoe.client.errors import TransportError, error_for
from caldoe.schemas import RESPONSE_MODELS
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.sweep import SweepResponse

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


def study_name(request: Mapping[str, Any]) -> str:
    study = request.get("study")
    if not isinstance(study, str):
        raise ValueError("the request needs a 'study' name")
    return study


def require_study(request: Mapping[str, Any], study: str, call: str) -> None:
    if study_name(request) != study:
        raise ValueError(f"{call} takes a {study} request, not a {request['study']!r} one")


def study_path(request: Mapping[str, Any], action: str) -> str:
    return f"/v1/studies/{study_name(request)}/{action}"


#: The set-up studies' answers by action; the analysis studies (``RESPONSE_MODELS``) answer
#: their analyze (and the network's adjust) route with their own model.
SETUP_ANSWERS: dict[str, type[BaseModel]] = {
    "analyze": AnalyzeResponse,
    "optimize": OptimizeResponse,
    "sweep": SweepResponse,
}


def answer_model(study: str, action: str) -> type[BaseModel]:
    """The response model the OpenAPI document declares for ``POST
    /v1/studies/{study}/{action}``: the study's own (``RESPONSE_MODELS``) for an analysis
    study's analyze or adjust, else the set-up studies' model of that action."""
    own = RESPONSE_MODELS.get(study)
    if own is not None:
        if action not in ("analyze", "adjust"):
            raise ValueError(
                f"{study} only analyzes (analyze{', adjust' if study == 'network' else ''}); "
                f"there is no {action!r} route for it"
            )
        return own
    if action not in SETUP_ANSWERS:
        raise ValueError(f"unknown action {action!r}; use {sorted(SETUP_ANSWERS)}")
    return SETUP_ANSWERS[action]


def read_answer(response: httpx.Response, study: str, action: str) -> BaseModel:
    """A study route's 200 answer, parsed as the model its route declares."""
    return answer_model(study, action).model_validate_json(response.content)


def adjust_body(request: BaseModel | Mapping[str, Any], csv: str | bytes | None) -> dict[str, Any]:
    """A network request for the adjust route, with the readings of a CSV file (its text,
    sent unchanged as ``observations_csv``) when one is given."""
    body = as_dict(request)
    require_study(body, "network", "adjust")
    if csv is not None:
        body["observations_csv"] = csv.decode("utf-8-sig") if isinstance(csv, bytes) else csv
        body.pop("observations", None)
    return body


def answer_body(answer: BaseModel | Mapping[str, Any]) -> dict[str, Any]:
    """A saved answer (a response model, or its decoded JSON) as the figure route's body."""
    return answer.model_dump(mode="json") if isinstance(answer, BaseModel) else dict(answer)


FIGURE_FORMATS = ("svg", "png", "json", "html")  # html: a calibration's report


class Figure:
    """A figure as the server drew it: its bytes and their media type (``image/svg+xml``,
    ``image/png``, ``application/json`` for a plan's geometry, or ``text/html`` for a
    calibration's report).  ``save(path)`` writes
    the bytes unchanged."""

    def __init__(self, content: bytes, media_type: str, kind: str) -> None:
        self.content = content
        self.media_type = media_type
        self.kind = kind

    @property
    def format(self) -> str:
        known = {"image/svg+xml": "svg", "image/png": "png", "text/html": "html"}
        return known.get(self.media_type, "json")

    def save(self, path: str | Path) -> None:
        Path(path).write_bytes(self.content)

    def __repr__(self) -> str:
        return f"Figure(kind={self.kind!r}, {self.media_type}, {len(self.content)} bytes)"


def figure_params(kind: str, fmt: str, action: str | None) -> dict[str, str]:
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"format must be one of {FIGURE_FORMATS}, got {fmt!r}")
    params = {"kind": kind, "format": fmt}
    if action is not None:
        params["action"] = action
    return params


def read_figure(response: httpx.Response, kind: str) -> Figure:
    media = response.headers.get("content-type", "application/octet-stream").split(";")[0]
    return Figure(response.content, media, kind)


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
