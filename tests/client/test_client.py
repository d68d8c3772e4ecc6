"""The client against a mock transport: typed errors, retries, idempotency keys."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest

from caldoe.client import AsyncClient, Client, InvalidRequest, NotFound, RateLimited, TransportError
from caldoe.schemas import PrecalibrationRequest


def _client(handler, **kw) -> Client:  # type: ignore[no-untyped-def]
    http = httpx.Client(transport=httpx.MockTransport(handler), base_url="http://caldoe")
    return Client("http://caldoe", http=http, backoff_s=0.0, **kw)


def test_field_errors_are_carried_by_typed_exceptions() -> None:
    detail = [{"loc": ["setup", "r1"], "msg": "r1 must be smaller than R", "type": "x"}]

    def handler(request: httpx.Request) -> httpx.Response:
        return httpx.Response(422, json={"detail": detail})

    with pytest.raises(InvalidRequest) as info, _client(handler) as c:
        c.analyze({"study": "precalibration", "setup": {"r1": 5000}})
    assert info.value.status_code == 422
    assert info.value.errors == detail
    assert "setup.r1: r1 must be smaller than R" in str(info.value)


def test_not_found_and_rate_limited() -> None:
    codes = iter([404, 429])

    def handler(request: httpx.Request) -> httpx.Response:
        return httpx.Response(next(codes), json={"detail": "nope"})

    with _client(handler) as c:
        with pytest.raises(NotFound):
            c.job("abc")
        with pytest.raises(RateLimited):
            c.optimize({"study": "precalibration"})


def test_retries_503_and_connection_errors_with_one_idempotency_key() -> None:
    seen: list[str | None] = []
    answers = iter(["connect", 503, 202])

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers.get("idempotency-key"))
        a = next(answers)
        if a == "connect":
            raise httpx.ConnectError("refused", request=request)
        if a == 503:
            return httpx.Response(503, json={"detail": "busy"})
        return httpx.Response(
            202,
            json={
                "id": "j1",
                "status": "queued",
                "created": 0.0,
                "progress": {"done": 0, "failed": 0, "total": 1},
            },
        )

    with _client(handler) as c:
        job = c.submit([PrecalibrationRequest(study="precalibration")])
    assert job.id == "j1"
    assert len(seen) == 3 and len(set(seen)) == 1 and seen[0]


def test_gives_up_after_the_retries() -> None:
    def handler(request: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("refused", request=request)

    with pytest.raises(TransportError, match="cannot reach"), _client(handler, retries=2) as c:
        c.studies()


def test_models_are_sent_as_their_json() -> None:
    bodies: list[dict] = []  # type: ignore[type-arg]

    def handler(request: httpx.Request) -> httpx.Response:
        bodies.append(json.loads(request.content))
        assert request.url.path == "/v1/studies/precalibration/analyze"
        return httpx.Response(500, json={"detail": "x"})

    with pytest.raises(Exception), _client(handler, retries=0) as c:  # noqa: B017
        c.analyze(PrecalibrationRequest(study="precalibration", coverage=0.9))
    assert bodies == [{"study": "precalibration", "coverage": 0.9}]


def test_async_client_shares_the_behaviour() -> None:
    def handler(request: httpx.Request) -> httpx.Response:
        return httpx.Response(422, json={"detail": [{"loc": ["coverage"], "msg": "bad"}]})

    async def go() -> None:
        http = httpx.AsyncClient(transport=httpx.MockTransport(handler), base_url="http://caldoe")
        async with AsyncClient("http://caldoe", http=http) as c:
            with pytest.raises(InvalidRequest):
                await c.analyze({"study": "precalibration"})
        await http.aclose()

    asyncio.run(go())
