"""The Dask executor against real ``dask scheduler`` and ``dask worker`` processes on
loopback: it survives losing its scheduler, follows the live worker count, and lets
``caldoe serve`` start while the scheduler is down."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

pytest.importorskip("distributed")

from caldoe.service.jobs.batch import run_local  # noqa: E402
from caldoe.service.jobs.dispatcher import Dispatcher  # noqa: E402
from caldoe.service.jobs.executors import DaskPool  # noqa: E402
from caldoe.service.jobs.store import ItemIn, JobStore  # noqa: E402

BIN = Path(sys.executable).parent
#: An analyze item of about 0.2 s (a 200,000-draw Monte Carlo check).
ITEM = {"study": "precalibration", "monte_carlo": {"samples": 200_000}}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")


class Cluster:
    """A scheduler and workers as separate processes, killed at the end."""

    def __init__(self) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler: subprocess.Popen[bytes] | None = None
        self.workers: list[subprocess.Popen[bytes]] = []

    def _spawn(self, *args: str) -> subprocess.Popen[bytes]:
        return subprocess.Popen(
            [str(BIN / "dask"), *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def start_scheduler(self) -> None:
        self.scheduler = self._spawn("scheduler", "--port", str(self.port), "--no-dashboard")

        def listening() -> bool:
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", self.port)) == 0

        _wait(listening, 60, "the scheduler to listen")

    def add_worker(self) -> None:
        self.workers.append(
            self._spawn("worker", self.address, "--nthreads", "1", "--no-dashboard")
        )

    def kill_scheduler(self) -> None:
        assert self.scheduler is not None
        self.scheduler.send_signal(signal.SIGKILL)
        self.scheduler.wait(10)
        self.scheduler = None

    def close(self) -> None:
        for p in [*self.workers, *([self.scheduler] if self.scheduler else [])]:
            if p.poll() is None:
                p.kill()
            p.wait(10)


@pytest.fixture
def cluster() -> Iterator[Cluster]:
    c = Cluster()
    try:
        yield c
    finally:
        c.close()


def _items(store: JobStore, job_id: str) -> list[tuple[int, str]]:
    with store._connect() as db:  # noqa: SLF001 - the test reads the states directly
        rows = db.execute(
            "SELECT idx, state FROM items WHERE job_id = ? ORDER BY idx", (job_id,)
        ).fetchall()
    return [(int(i), str(s)) for i, s in rows]


def _dispatching(
    cluster: Cluster, tmp_path: Path, items: int
) -> tuple[JobStore, str, list[DaskPool], Dispatcher]:
    """A running cluster, a store with a job of ``items`` analyze items, and a dispatcher
    on a DaskPool (the pools it made are listed as they are made)."""
    cluster.start_scheduler()
    cluster.add_worker()
    store = JobStore(tmp_path / "jobs.sqlite")
    job_id, _ = store.create_job(
        owner="lab", items=[ItemIn(str(i), "analyze", ITEM) for i in range(items)]
    )
    pools: list[DaskPool] = []

    def factory() -> DaskPool:
        pools.append(DaskPool(cluster.address, time_limit_s=60.0, watch_interval_s=0.2))
        return pools[-1]

    disp = Dispatcher(store, factory, heartbeat_s=0.2)
    disp.start()
    return store, job_id, pools, disp


def test_a_job_survives_its_scheduler_killed_and_restarted(
    cluster: Cluster, tmp_path: Path
) -> None:
    store, job_id, pools, disp = _dispatching(cluster, tmp_path, 20)
    try:
        _wait(
            lambda: sum(s == "done" for _, s in _items(store, job_id)) >= 3,
            120,
            "the first items",
        )
        cluster.kill_scheduler()  # its workers exit with it, as Dask workers do
        # nothing is claimed while the scheduler is away, once the pool's watch has seen it
        # go (a readiness signal, not a sleep: with the cores busy the watch runs late)
        _wait(lambda: pools[0].slots == 0, 60, "the pool to see its scheduler gone")
        cluster.start_scheduler()
        cluster.add_worker()
        _wait(
            lambda: all(s in ("done", "failed") for _, s in _items(store, job_id)),
            180,
            "the job to finish after the restart",
        )
    finally:
        disp.stop()
    states = _items(store, job_id)
    assert [s for _, s in states] == ["done"] * 20  # nothing failed, nothing left running
    lines = [json.loads(x) for x in store.results(job_id=job_id)]
    assert sorted(x["index"] for x in lines) == list(range(20))  # each exactly once
    with store._connect() as db:  # noqa: SLF001
        attempts = [
            a for (a,) in db.execute("SELECT attempts FROM items WHERE job_id = ?", (job_id,))
        ]
    assert max(attempts) >= 2  # the item running at the kill was requeued, not failed


def test_a_worker_added_mid_job_raises_the_live_slot_count(
    cluster: Cluster, tmp_path: Path
) -> None:
    store, job_id, pools, disp = _dispatching(cluster, tmp_path, 30)
    try:
        _wait(lambda: bool(pools) and pools[0].slots == 1, 60, "one slot")
        cluster.add_worker()
        _wait(lambda: pools[0].slots == 2, 60, "the second worker's slot")
        _wait(
            lambda: (r := store.service_state("dispatcher")) is not None and r[0]["slots"] == 2,
            10,
            "the heartbeat to report two slots",
        )
        _wait(
            lambda: all(s == "done" for _, s in _items(store, job_id)),
            180,
            "the job to finish",
        )
    finally:
        disp.stop()
    assert sum(1 for _ in store.results(job_id=job_id)) == 30


def test_a_batch_run_writes_every_line_across_a_scheduler_restart(cluster: Cluster) -> None:
    """``caldoe batch --dask``'s loop: a lost item is run again, not written as failed."""
    cluster.start_scheduler()
    cluster.add_worker()
    pool = DaskPool(cluster.address, time_limit_s=60.0, watch_interval_s=0.2)
    items = [(str(i), "analyze", json.dumps(ITEM)) for i in range(16)]
    lines: list[dict] = []  # type: ignore[type-arg]

    def on_line(line: str, ok: bool) -> None:
        lines.append(json.loads(line))
        if len(lines) == 3:
            cluster.kill_scheduler()
            cluster.start_scheduler()
            cluster.add_worker()

    try:
        left = run_local(items, pool, on_line, patience_s=120)
    finally:
        pool.close()
    assert left.missing == []
    assert sorted(x["index"] for x in lines) == list(range(16))
    assert all(x["status"] == "done" for x in lines)


def test_serve_starts_with_the_scheduler_down_and_runs_the_job_once_it_appears(
    cluster: Cluster, tmp_path: Path
) -> None:
    port = _free_port()
    env = {
        **os.environ,
        "CALDOE_DASK_SCHEDULER": cluster.address,
        "CALDOE_DB_PATH": str(tmp_path / "jobs.sqlite"),
        "CALDOE_WARM": "0",
    }
    env.pop("CALDOE_API_KEYS", None)
    serve = subprocess.Popen(
        [str(BIN / "caldoe"), "serve", "--port", str(port), "--workers", "1"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:

        def health() -> dict | None:  # type: ignore[type-arg]
            try:
                return httpx.get(f"{base}/v1/health", timeout=2).json()
            except httpx.HTTPError:
                return None

        _wait(lambda: (h := health()) is not None and h["dispatching"], 120, "caldoe serve")
        h = health()
        assert h is not None and h["executor"] == "dask"
        assert h["executor_state"]["status"] == "disconnected"
        assert cluster.address in h["executor_state"]["error"]
        r = httpx.post(
            f"{base}/v1/jobs",
            json={"requests": [{**ITEM, "action": "analyze", "id": str(i)} for i in range(4)]},
            timeout=10,
        )
        assert r.status_code == 202, r.text
        job = r.json()["id"]
        cluster.start_scheduler()
        cluster.add_worker()

        def finished() -> bool:
            got = httpx.get(f"{base}/v1/jobs/{job}", timeout=5).json()
            return got["status"] == "done"

        _wait(finished, 180, "the queued job to run")
        lines = httpx.get(f"{base}/v1/jobs/{job}/results", timeout=10).text.splitlines()
        assert sorted(json.loads(x)["index"] for x in lines) == [0, 1, 2, 3]
        assert all(json.loads(x)["status"] == "done" for x in lines)
        h = health()
        assert h is not None and h["executor_state"]["status"] == "connected"
        assert h["executor_state"]["slots"] == 1
    finally:
        os.killpg(serve.pid, signal.SIGTERM)
        serve.wait(30)
