from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.service.config import Settings
from caldoe.service.http.app import create_app

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def example(name: str) -> dict[str, Any]:
    return json.loads((EXAMPLES / name).read_text())


def make_settings(tmp: Path, **kw: Any) -> Settings:
    base = dict(
        db_path=tmp / "jobs.sqlite",
        workers=2,
        request_time_limit_s=30.0,
        poll_interval_s=0.02,
        warm=False,  # a test app does not warm the whole catalogue in the background
        # one light worker: an app's lifespan starts every pool worker, each loading the
        # engine (seconds of CPU), and many tests start an app of their own
        max_concurrent_light=1,
    )
    base.update(kw)
    return Settings(**base)


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """A served app with a dispatching local pool (shared by a module's tests)."""
    app = create_app(make_settings(tmp_path_factory.mktemp("svc")))
    with TestClient(app) as c:
        yield c


def wait_workers(c: TestClient, timeout_s: float = 300.0) -> None:
    """Until health says every worker of the app's solve and light pools is ready."""
    import time

    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        h = c.get("/v1/health").json()
        if h["workers_ready"] == h["workers_total"]:
            return
        time.sleep(0.1)
    raise AssertionError(f"workers not ready after {timeout_s} s: {h}")


def wait_done(
    c: TestClient, job_id: str, headers: dict[str, str] | None = None, timeout_s: float = 120.0
) -> dict[str, Any]:
    import time

    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        body = c.get(f"/v1/jobs/{job_id}", headers=headers or {}).json()
        if body["status"] in ("done", "cancelled"):
            return body  # type: ignore[no-any-return]
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} not done in {timeout_s} s")


def results_of(
    c: TestClient, job_id: str, headers: dict[str, str] | None = None
) -> list[dict[str, Any]]:
    """A job's result lines, decoded."""
    r = c.get(f"/v1/jobs/{job_id}/results", headers=headers or {})
    assert r.status_code == 200, r.text
    return [json.loads(x) for x in r.text.splitlines()]
