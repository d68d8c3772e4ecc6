"""The asynchronous client: the same calls as :class:`client.Client`, awaited."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Iterable, Mapping
from typing import Any

import httpx
from pydantic import BaseModel

from caldoe.client import _base
from caldoe.client.progress import ProgressBar
from caldoe.schemas.catalogue import StudiesPublic
from caldoe.schemas.jobs import JobPublic, JobsPublic, ResultLine
from caldoe.schemas.network import NetworkResponse
from caldoe.schemas.network_design import NetworkDesignResponse
from caldoe.schemas.responses import OptimizeResponse
from caldoe.schemas.sweep import SweepResponse


class AsyncClient:
    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout: httpx.Timeout | float = _base.DEFAULT_TIMEOUT,
        retries: int = 3,
        backoff_s: float = 0.25,
        http: httpx.AsyncClient | None = None,
    ) -> None:
        self._cfg = _base.Config(base_url, api_key, retries, backoff_s)
        self._http = http or httpx.AsyncClient(base_url=self._cfg.base_url, timeout=timeout)
        self._own = http is None

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        if self._own:
            await self._http.aclose()

    async def _send(
        self,
        method: str,
        path: str,
        *,
        json: Any = None,
        headers: Mapping[str, str] | None = None,
        params: Mapping[str, Any] | None = None,
    ) -> httpx.Response:
        attempt = 0
        while True:
            try:
                response = await self._http.request(
                    method, path, json=json, params=params, headers=self._cfg.headers(headers)
                )
            except _base.TRANSPORT_ERRORS as exc:
                if not _base.should_retry(None, attempt, self._cfg):
                    raise _base.transport_error(exc, self._cfg.base_url + path) from exc
            else:
                if not _base.should_retry(response, attempt, self._cfg):
                    return _base.check(response)
            await asyncio.sleep(self._cfg.delay(attempt))
            attempt += 1

    async def health(self) -> dict[str, Any]:
        return dict((await self._send("GET", "/v1/health")).json())

    async def studies(self) -> StudiesPublic:
        return StudiesPublic.model_validate_json((await self._send("GET", "/v1/studies")).content)

    async def analyze(self, request: BaseModel | Mapping[str, Any]) -> Any:
        """Analyze a request: the answer is the study's own response model, the one its
        route declares (``AnalyzeResponse`` for the set-up studies, ``NetworkResponse``,
        ``IdentificationResponse``, ... for the others)."""
        return await self._study("analyze", _base.as_dict(request))

    async def optimize(self, request: BaseModel | Mapping[str, Any]) -> OptimizeResponse:
        """Optimize a set-up study's request (the analysis studies have no optimize)."""
        return await self._study("optimize", _base.as_dict(request))  # type: ignore[no-any-return]

    async def sweep(self, request: BaseModel | Mapping[str, Any]) -> SweepResponse:
        """Sweep one set-up variable (the request's ``sweep``)."""
        return await self._study("sweep", _base.as_dict(request))  # type: ignore[no-any-return]

    async def adjust(
        self, request: BaseModel | Mapping[str, Any], *, csv: str | bytes | None = None
    ) -> NetworkResponse:
        """Adjust a network's measured readings (``POST /v1/studies/network/adjust``).

        ``csv`` is a readings file's text or bytes (see ``examples/network_adjust.csv``),
        sent unchanged as the request's ``observations_csv``."""
        return await self._study("adjust", _base.adjust_body(request, csv))  # type: ignore[no-any-return]

    async def design_network(self, request: BaseModel | Mapping[str, Any]) -> NetworkDesignResponse:
        """Design a network: where the stations stand (the network_design study)."""
        body = _base.as_dict(request)
        _base.require_study(body, "network_design", "design_network")
        return await self._study("analyze", body)  # type: ignore[no-any-return]

    async def figure(
        self,
        request: BaseModel | Mapping[str, Any],
        *,
        kind: str = "plan",
        format: str = "svg",  # noqa: A002 - the route's query name
        action: str | None = None,
    ) -> _base.Figure:
        """A figure of a request, run and drawn by the server (``POST .../figure``)."""
        body = _base.as_dict(request)
        r = await self._send(
            "POST",
            _base.study_path(body, "figure"),
            json=body,
            params=_base.figure_params(kind, format, action),
        )
        return _base.read_figure(r, kind)

    async def figure_of(
        self,
        answer: BaseModel | Mapping[str, Any],
        *,
        kind: str = "plan",
        format: str = "svg",  # noqa: A002 - the route's query name
    ) -> _base.Figure:
        """A figure of a saved answer (``POST /v1/figures/{kind}``), as ``caldoe plot``
        draws it."""
        body = _base.answer_body(answer)
        r = await self._send(
            "POST", f"/v1/figures/{kind}", json=body, params=_base.figure_params(kind, format, None)
        )
        return _base.read_figure(r, kind)

    async def _study(self, action: str, body: dict[str, Any]) -> Any:
        r = await self._send("POST", _base.study_path(body, action), json=body)
        return _base.read_answer(r, _base.study_name(body), action)

    async def submit(
        self,
        requests: Iterable[BaseModel | Mapping[str, Any]],
        *,
        idempotency_key: str | None = None,
    ) -> AsyncJob:
        key = idempotency_key or _base.new_idempotency_key()
        r = await self._send(
            "POST", "/v1/jobs", json=_base.batch_body(requests), headers={"Idempotency-Key": key}
        )
        return AsyncJob(self, JobPublic.model_validate_json(r.content))

    async def jobs(self, *, limit: int = 100, offset: int = 0) -> JobsPublic:
        r = await self._send("GET", "/v1/jobs", params={"limit": limit, "offset": offset})
        return JobsPublic.model_validate_json(r.content)

    async def _job(self, job_id: str, **params: Any) -> JobPublic:
        r = await self._send("GET", f"/v1/jobs/{job_id}", params=params)
        return JobPublic.model_validate_json(r.content)


class AsyncJob:
    def __init__(self, client: AsyncClient, state: JobPublic) -> None:
        self._client = client
        self.state = state

    @property
    def id(self) -> str:
        return self.state.id

    async def refresh(self) -> JobPublic:
        self.state = await self._client._job(self.id, limit=1)
        return self.state

    async def wait(
        self, *, progress: bool = False, poll_s: float = 0.5, timeout_s: float | None = None
    ) -> JobPublic:
        bar = ProgressBar(self.state.progress.total) if progress else None
        t_end = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            s = await self.refresh()
            if bar:
                bar.update(
                    s.progress.done, s.progress.failed, final=s.status in ("done", "cancelled")
                )
            if s.status in ("done", "cancelled"):
                return s
            if t_end is not None and time.monotonic() > t_end:
                raise TimeoutError(f"job {self.id} still {s.status} after {timeout_s} s")
            await asyncio.sleep(poll_s)

    async def results(self) -> AsyncIterator[ResultLine]:
        async with self._client._http.stream(
            "GET", f"/v1/jobs/{self.id}/results", headers=self._client._cfg.headers()
        ) as r:
            if r.status_code >= 400:
                await r.aread()
                _base.check(r)
            async for line in r.aiter_lines():
                if line.strip():
                    yield ResultLine.model_validate_json(line)

    async def cancel(self) -> JobPublic:
        r = await self._client._send("DELETE", f"/v1/jobs/{self.id}")
        self.state = JobPublic.model_validate_json(r.content)
        return self.state
