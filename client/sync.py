"""The synchronous client."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Mapping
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


class Client:
    """caldoe's REST API from Python.

    ``Client(base_url, api_key=None)``; a context manager.  The transport is injectable
    (``http=httpx.Client(transport=...)``, or FastAPI's ``TestClient``).  Connection errors
    and 503 answers are retried with exponential backoff; job submissions carry an
    idempotency key, so a retried submission never makes a second job.
    """

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout: httpx.Timeout | float = _base.DEFAULT_TIMEOUT,
        retries: int = 3,
        backoff_s: float = 0.25,
        http: httpx.Client | None = None,
    ) -> None:
        self._cfg = _base.Config(base_url, api_key, retries, backoff_s)
        self._http = http or httpx.Client(base_url=self._cfg.base_url, timeout=timeout)
        self._own = http is None

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._own:
            self._http.close()

    def _send(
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
                response = self._http.request(
                    method, path, json=json, params=params, headers=self._cfg.headers(headers)
                )
            except _base.TRANSPORT_ERRORS as exc:
                if not _base.should_retry(None, attempt, self._cfg):
                    raise _base.transport_error(exc, self._cfg.base_url + path) from exc
            else:
                if not _base.should_retry(response, attempt, self._cfg):
                    return _base.check(response)
            time.sleep(self._cfg.delay(attempt))
            attempt += 1

    def health(self) -> dict[str, Any]:
        return dict(self._send("GET", "/v1/health").json())

    def studies(self) -> StudiesPublic:
        return StudiesPublic.model_validate_json(self._send("GET", "/v1/studies").content)

    def analyze(self, request: BaseModel | Mapping[str, Any]) -> Any:
        """Analyze a request: the answer is the study's own response model, the one its
        route declares (``AnalyzeResponse`` for the set-up studies, ``NetworkResponse``,
        ``IdentificationResponse``, ... for the others)."""
        return self._study("analyze", _base.as_dict(request))

    def optimize(self, request: BaseModel | Mapping[str, Any]) -> OptimizeResponse:
        """Optimize a set-up study's request (the analysis studies have no optimize)."""
        return self._study("optimize", _base.as_dict(request))  # type: ignore[no-any-return]

    def sweep(self, request: BaseModel | Mapping[str, Any]) -> SweepResponse:
        """Sweep one set-up variable (the request's ``sweep``)."""
        return self._study("sweep", _base.as_dict(request))  # type: ignore[no-any-return]

    def adjust(
        self, request: BaseModel | Mapping[str, Any], *, csv: str | bytes | None = None
    ) -> NetworkResponse:
        """Adjust a network's measured readings (``POST /v1/studies/network/adjust``).

        ``csv`` is a readings file's text or bytes (see ``examples/network_adjust.csv``),
        sent unchanged as the request's ``observations_csv``."""
        return self._study("adjust", _base.adjust_body(request, csv))  # type: ignore[no-any-return]

    def design_network(self, request: BaseModel | Mapping[str, Any]) -> NetworkDesignResponse:
        """Design a network: where the stations stand (the network_design study)."""
        body = _base.as_dict(request)
        _base.require_study(body, "network_design", "design_network")
        return self._study("analyze", body)  # type: ignore[no-any-return]

    def figure(
        self,
        request: BaseModel | Mapping[str, Any],
        *,
        kind: str = "plan",
        format: str = "svg",  # noqa: A002 - the route's query name
        action: str | None = None,
    ) -> _base.Figure:
        """A figure of a request, run and drawn by the server (``POST .../figure``)."""
        body = _base.as_dict(request)
        r = self._send(
            "POST",
            _base.study_path(body, "figure"),
            json=body,
            params=_base.figure_params(kind, format, action),
        )
        return _base.read_figure(r, kind)

    def figure_of(
        self,
        answer: BaseModel | Mapping[str, Any],
        *,
        kind: str = "plan",
        format: str = "svg",  # noqa: A002 - the route's query name
    ) -> _base.Figure:
        """A figure of a saved answer (``POST /v1/figures/{kind}``), as ``caldoe plot``
        draws it."""
        body = _base.answer_body(answer)
        r = self._send(
            "POST", f"/v1/figures/{kind}", json=body, params=_base.figure_params(kind, format, None)
        )
        return _base.read_figure(r, kind)

    def _study(self, action: str, body: dict[str, Any]) -> Any:
        r = self._send("POST", _base.study_path(body, action), json=body)
        return _base.read_answer(r, _base.study_name(body), action)

    def submit(
        self,
        requests: Iterable[BaseModel | Mapping[str, Any]],
        *,
        idempotency_key: str | None = None,
    ) -> Job:
        key = idempotency_key or _base.new_idempotency_key()
        r = self._send(
            "POST", "/v1/jobs", json=_base.batch_body(requests), headers={"Idempotency-Key": key}
        )
        return Job(self, JobPublic.model_validate_json(r.content))

    def job(self, job_id: str) -> Job:
        return Job(self, self._job(job_id))

    def jobs(self, *, limit: int = 100, offset: int = 0) -> JobsPublic:
        r = self._send("GET", "/v1/jobs", params={"limit": limit, "offset": offset})
        return JobsPublic.model_validate_json(r.content)

    def _job(self, job_id: str, **params: Any) -> JobPublic:
        return JobPublic.model_validate_json(
            self._send("GET", f"/v1/jobs/{job_id}", params=params).content
        )

    def _results(self, job_id: str) -> Iterator[ResultLine]:
        with self._http.stream(
            "GET", f"/v1/jobs/{job_id}/results", headers=self._cfg.headers()
        ) as r:
            if r.status_code >= 400:
                r.read()
                _base.check(r)
            for line in r.iter_lines():
                if line.strip():
                    yield ResultLine.model_validate_json(line)

    def _cancel(self, job_id: str) -> JobPublic:
        return JobPublic.model_validate_json(self._send("DELETE", f"/v1/jobs/{job_id}").content)


class Job:
    """A submitted batch job."""

    def __init__(self, client: Client, state: JobPublic) -> None:
        self._client = client
        self.state = state

    @property
    def id(self) -> str:
        return self.state.id

    def refresh(self) -> JobPublic:
        self.state = self._client._job(self.id, limit=1)
        return self.state

    def wait(
        self, *, progress: bool = False, poll_s: float = 0.5, timeout_s: float | None = None
    ) -> JobPublic:
        """Poll until the job is done or cancelled; optionally draw a progress bar."""
        bar = ProgressBar(self.state.progress.total) if progress else None
        t_end = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            s = self.refresh()
            if bar:
                bar.update(
                    s.progress.done, s.progress.failed, final=s.status in ("done", "cancelled")
                )
            if s.status in ("done", "cancelled"):
                return s
            if t_end is not None and time.monotonic() > t_end:
                raise TimeoutError(f"job {self.id} still {s.status} after {timeout_s} s")
            time.sleep(poll_s)

    def results(self) -> Iterator[ResultLine]:
        """The finished results, streamed as they are stored."""
        return self._client._results(self.id)

    def cancel(self) -> JobPublic:
        self.state = self._client._cancel(self.id)
        return self.state
