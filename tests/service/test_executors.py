"""Executors: a crashing or hanging item fails alone; Dask gives the local pool's results."""

from __future__ import annotations

import json

import pytest

from caldoe.service.jobs.batch import run_local
from caldoe.service.jobs.executors import DaskPool, LocalPool
from tests.service.faulty import crash_or_hang


def _run(executor, items):  # type: ignore[no-untyped-def]
    lines: list[dict] = []  # type: ignore[type-arg]
    run_local(items, executor, lambda line, ok: lines.append(json.loads(line)))
    return sorted(lines, key=lambda x: x["index"])


def test_a_crash_or_a_hang_fails_only_that_item() -> None:
    pool = LocalPool(2, time_limit_s=2.0, target=crash_or_hang)
    items = [
        (str(i), "analyze", json.dumps({"tag": t}))
        for i, t in enumerate(["ok", "crash", "ok", "hang", "ok", "ok"])
    ]
    try:
        lines = _run(pool, items)
    finally:
        pool.close()
    status = [x["status"] for x in lines]
    assert status == ["done", "failed", "done", "failed", "done", "done"]
    assert (
        lines[1]["error"]["type"] == "worker_crash"
        and "exit code 3" in lines[1]["error"]["message"]
    )
    assert lines[3]["error"]["type"] == "time_limit"


def test_a_pool_used_again_after_close_reports_a_crash_as_a_crash() -> None:
    """An app whose lifespan ends and starts again (schemathesis does so per operation)
    reuses its closed solve pool: a worker dying in a later item was reported as
    "the pool was closed under this item", a cancel, which the API answered as 5xx."""
    pool = LocalPool(1, time_limit_s=5.0, target=crash_or_hang)
    try:
        assert pool.run(0, "analyze", json.dumps({"tag": "ok"}))[0]
        pool.close()
        ok, payload = pool.run(0, "analyze", json.dumps({"tag": "crash"}))
        assert not ok and json.loads(payload)["type"] == "worker_crash"
        assert pool.run(0, "analyze", json.dumps({"tag": "ok"}))[0]
    finally:
        pool.close()


BATCH = [
    ("a", "analyze", json.dumps({"study": "precalibration"})),
    ("b", "optimize", json.dumps({"study": "precalibration", "solver": {"starts": 3}})),
    (
        "c",
        "analyze",
        json.dumps(
            {
                "study": "point",
                "baseline": {"L": 1610, "covariance": [[0.01, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]]},
            }
        ),
    ),
    ("d", "analyze", json.dumps({"study": "precalibration", "setup": {"r1": 5000}})),
]


def _numbers(line: dict) -> object:  # type: ignore[type-arg]
    r = line["result"]
    if r is None:
        return line["error"]["message"]
    return (
        r.get("objective_value"),
        r["setup"],
        {
            k: (v["value"], v["worst_case"], v["standard_uncertainty"])
            for k, v in r["estimates"].items()
        },
    )


def test_dask_cluster_gives_the_local_pool_results() -> None:
    distributed = pytest.importorskip("distributed")
    local = LocalPool(2, time_limit_s=60.0)
    try:
        expected = _run(local, BATCH)
    finally:
        local.close()
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        pool = DaskPool(cluster.scheduler_address, time_limit_s=60.0)
        try:
            got = _run(pool, BATCH)
        finally:
            pool.close()
    assert [x["status"] for x in got] == ["done", "done", "done", "failed"]
    assert [_numbers(x) for x in got] == [_numbers(x) for x in expected]


def test_a_dask_items_time_limit_counts_from_its_start_on_a_worker() -> None:
    """Three 4 s items on one worker thread, submitted at once: the last waits 8 s in the
    worker's queue, past the 1 s limit plus the 5 s grace, and must not fail for it."""
    distributed = pytest.importorskip("distributed")
    items = [(str(i), "analyze", json.dumps({"tag": "slow", "seconds": 4.0})) for i in range(3)]
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        pool = DaskPool(
            cluster.scheduler_address,
            time_limit_s=1.0,
            slots=3,
            target=crash_or_hang,
            watch_interval_s=0.2,
        )
        try:
            assert pool.wait_connected(30)
            lines = _run(pool, items)
            # a hung item still fails, at the limit (plus grace) from its start
            (hung,) = _run(pool, [("h", "analyze", json.dumps({"tag": "hang"}))])
        finally:
            pool.close()
    assert [x["status"] for x in lines] == ["done", "done", "done"], lines
    assert hung["status"] == "failed" and hung["error"]["type"] == "time_limit"


class _Away:
    """An executor whose cluster never comes: no slots, every run lost."""

    slots = 0

    def state(self) -> dict:  # type: ignore[type-arg]
        return {"kind": "dask", "connected": False, "workers": 0, "slots": 0}

    def run(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("nothing runs without a slot")

    def close(self) -> None:
        pass


def test_a_run_without_a_cluster_names_the_items_left() -> None:
    items = [(str(i), "analyze", "{}") for i in range(4)]
    lines: list[str] = []
    left = run_local(items, _Away(), lambda line, ok: lines.append(line), skip={1}, patience_s=0.5)
    assert lines == [] and left.missing == [0, 2, 3]
