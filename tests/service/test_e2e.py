"""End to end: a real uvicorn server on loopback, driven by the client; kill and restart."""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from caldoe.client import AsyncClient, Client, InvalidRequest
from caldoe.schemas import PrecalibrationRequest
from caldoe.service.jobs.store import JobStore
from tests.service.conftest import example


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """``caldoe serve`` in its own process group, so a SIGKILL takes its workers too."""

    def __init__(self, db: Path, port: int, **env: str) -> None:
        self.db, self.port, self.env = db, port, env
        self.url = f"http://127.0.0.1:{port}"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        env = dict(
            os.environ,
            CALDOE_DB_PATH=str(self.db),
            CALDOE_WORKERS="2",
            CALDOE_POLL_INTERVAL_S="0.02",
            CALDOE_WARM="false",
            **self.env,
        )
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "caldoe.service.cli", "serve", "--port", str(self.port)],
            env=env,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        with Client(self.url, retries=0) as c:
            for _ in range(300):
                try:
                    c.health()
                    return
                except Exception:  # noqa: BLE001 - not up yet
                    time.sleep(0.1)
        self.kill()
        raise AssertionError("the server did not start")

    def wait_workers(self, timeout_s: float = 300.0) -> None:
        """Until health says every worker of the solve and light pools has loaded the engine
        (the readiness signal: a request's time limit counts its worker's start)."""
        t_end = time.monotonic() + timeout_s
        with httpx.Client(base_url=self.url, timeout=10) as c:
            while time.monotonic() < t_end:
                h = c.get("/v1/health").json()
                if h["workers_total"] and h["workers_ready"] == h["workers_total"]:
                    return
                time.sleep(0.2)
        raise AssertionError(f"the workers were not ready after {timeout_s:.0f} s: {h}")

    def kill(self) -> None:
        assert self.proc is not None
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)


@pytest.fixture()
def server(tmp_path: Path) -> Iterator[Server]:
    s = Server(tmp_path / "jobs.sqlite", _free_port())
    s.start()
    yield s
    s.stop()


def test_client_against_a_real_server(server: Server) -> None:
    with Client(server.url) as c:
        assert {s.name for s in c.studies().data} >= {"precalibration", "point"}
        a = c.analyze(PrecalibrationRequest(study="precalibration"))
        assert a.estimates["L"].unit == "mm" and a.estimates["L"].worst_case > 0
        o = c.optimize(example("precalibration.json"))
        assert o.status == "optimal"
        with pytest.raises(InvalidRequest) as info:
            c.analyze({"study": "precalibration", "setup": {"r1": 9999}})
        assert info.value.errors[0]["loc"] == ["setup", "r1"]
        job = c.submit(example("batch.json")["requests"])
        final = job.wait(poll_s=0.1)
        assert final.status == "done" and final.progress.done == 5
        ids = [r.id for r in job.results()]
        assert sorted(ids) == sorted(r["id"] for r in example("batch.json")["requests"])

    async def go() -> None:
        async with AsyncClient(server.url) as ac:
            r = await ac.analyze(example("point_baseline.json"))
            assert r.ellipsoid is not None
            job = await ac.submit([{"study": "precalibration", "id": "x"}])
            await job.wait(poll_s=0.1)
            assert [r.id async for r in job.results()] == ["x"]

    asyncio.run(go())


def test_killed_service_loses_nothing_and_finishes_each_item_once(server: Server) -> None:
    n = 80  # 30 done before the kill, the rest after: each once
    items = [
        {
            "id": f"r{i}",
            "action": "optimize",
            "study": "precalibration",
            "setup": {"X1": -300 + 3 * i},
            "solver": {"starts": 2},
        }
        for i in range(n)
    ]
    with Client(server.url) as c:
        job = c.submit(items)
        for _ in range(600):
            if job.refresh().progress.done >= 30:
                break
            time.sleep(0.05)
    server.kill()  # mid-run, workers included
    store = JobStore(server.db)
    before = store.finished_at(job_id=job.id)
    assert 30 <= len(before) < n
    server.start()
    with Client(server.url) as c:
        final = c.job(job.id).wait(poll_s=0.1, timeout_s=240)
        lines = list(c.job(job.id).results())
    assert final.status == "done" and final.progress.done == n and final.progress.failed == 0
    assert sorted(x.index for x in lines) == list(range(n))  # each item exactly once
    assert [x.id for x in sorted(lines, key=lambda x: x.index)] == [f"r{i}" for i in range(n)]
    after = store.finished_at(job_id=job.id)
    assert all(after[i] == t for i, t in before.items())  # finished results were kept
