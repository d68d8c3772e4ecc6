"""A real ``caldoe serve`` under concurrent load and oversized requests (loopback only, every
loop bounded in count and time).

Once, two concurrent optimize requests crashed the HTTP worker (segfault: cached Ipopt
solvers shared by threads), and one accepted request could take gigabytes and ignore the
time limit.
"""

from __future__ import annotations

import collections
import contextlib
import math
import threading
import time
from collections.abc import Iterator

import httpx
import psutil
import pytest

from tests.service.test_e2e import Server, _free_port

TIME_LIMIT_S = 4.0


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(
        tmp_path_factory.mktemp("load") / "jobs.sqlite",
        _free_port(),
        CALDOE_HTTP_WORKERS="1",
        CALDOE_MAX_CONCURRENT_SOLVES="2",
        CALDOE_REQUEST_TIME_LIMIT_S=str(TIME_LIMIT_S),
    )
    s.start()
    try:
        s.wait_workers()
        with httpx.Client(base_url=s.url, timeout=120) as c:  # both solve workers' solvers built
            for _ in range(2):
                c.post(OPTIMIZE[0], json=OPTIMIZE[1]).raise_for_status()
        yield s
    finally:
        s.stop()


def _clients(
    url: str,
    plan: list[tuple[str, dict]],  # type: ignore[type-arg]
    successes: int,
    seconds: float = 180.0,
) -> tuple[collections.Counter[tuple[str, object]], list[int]]:
    """One thread per ``(path, body)`` posting until it has ``successes`` answers (a 429
    is retried after a pause) or ``seconds`` pass, whichever comes first: the load is a
    count of requests, not a throughput, so a busy machine only makes it take longer.
    Counts outcomes, and each client's successes."""
    counts: collections.Counter[tuple[str, object]] = collections.Counter()
    got = [0] * len(plan)
    lock = threading.Lock()
    t_end = time.monotonic() + seconds

    def client(i: int, path: str, body: dict) -> None:  # type: ignore[type-arg]
        with httpx.Client(base_url=url, timeout=60) as c:
            while got[i] < successes and time.monotonic() < t_end:
                try:
                    r = c.post(path, json=body)
                    outcome: object = r.status_code
                    if r.status_code == 200 and "optimize" in path:
                        outcome = r.json()["status"]
                except httpx.HTTPError as exc:
                    outcome = type(exc).__name__
                with lock:
                    counts[(path.rsplit("/", 1)[-1], outcome)] += 1
                if outcome in (200, "optimal"):
                    got[i] += 1
                elif outcome == 429:
                    time.sleep(0.05)
                else:
                    return  # a failure: the test names it

    threads = [threading.Thread(target=client, args=(i, *p)) for i, p in enumerate(plan)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(seconds + 120)
    return counts, got


@contextlib.contextmanager
def _health_probe(url: str, every: float) -> Iterator[list[float]]:
    """Polls ``/v1/health`` every ``every`` seconds while the block runs, and yields the
    list its latencies go into (an answer other than 200 counts as infinitely slow)."""
    latencies: list[float] = []
    done = threading.Event()

    def probe() -> None:
        with httpx.Client(base_url=url, timeout=30) as c:
            while not done.wait(every):
                t = time.monotonic()
                ok = c.get("/v1/health").status_code == 200
                latencies.append(time.monotonic() - t if ok else math.inf)

    prober = threading.Thread(target=probe)
    prober.start()
    try:
        yield latencies
    finally:
        done.set()
        prober.join(60)


def _tree_rss(pid: int) -> int:
    proc = psutil.Process(pid)
    return sum(p.memory_info().rss for p in [proc, *proc.children(recursive=True)])


OPTIMIZE = ("/v1/studies/precalibration/optimize", {"study": "precalibration"})
ANALYZE = ("/v1/studies/precalibration/analyze", {"study": "precalibration"})


def test_health_answers_while_the_openapi_document_is_built(one_worker: Server) -> None:
    """The first ``/openapi.json`` builds the document: 1.6 s of CPU idle, over 5 s on CI's
    busy step, where it held the event loop (and ``/v1/health``) all along and the docs
    test timed out.  It is built in the thread pool now.  (First in this file: the
    module's server has not built it yet.)"""
    with _health_probe(one_worker.url, every=0.1) as latencies:
        t0 = time.monotonic()
        r = httpx.get(f"{one_worker.url}/openapi.json", timeout=120)
        built_in = time.monotonic() - t0
    assert r.status_code == 200 and "/v1/health" in r.json()["paths"]
    assert built_in > 0.3 and len(latencies) >= 2, (built_in, latencies)  # it was built here
    assert max(latencies) < 1.0, latencies


def test_sixteen_concurrent_optimize_clients_on_one_http_worker(one_worker: Server) -> None:
    counts, got = _clients(one_worker.url, [OPTIMIZE] * 16, successes=2)
    outcomes = {k[1] for k in counts}
    assert outcomes <= {"optimal", 429}, counts
    assert got == [2] * 16, (got, counts)  # the solve pool kept working for every client
    with httpx.Client(base_url=one_worker.url) as c:  # and the server is still there
        assert c.get("/v1/health").status_code == 200
    assert one_worker.proc is not None and one_worker.proc.poll() is None


def test_mixed_analyze_and_optimize_load_has_no_failures(one_worker: Server) -> None:
    counts, got = _clients(one_worker.url, [ANALYZE] * 16 + [OPTIMIZE] * 8, successes=4)
    bad = {k: n for k, n in counts.items() if k[1] not in (200, 429, "optimal")}
    assert not bad, counts
    assert got == [4] * 24, (got, counts)


def _chain(links: int) -> dict:  # type: ignore[type-arg]
    return {
        "links": [
            {"convention": "dh", "a": 100.0, "alpha": 90.0 if i % 2 else -90.0, "d": 50.0}
            for i in range(links)
        ]
    }


def _example(name: str) -> dict:  # type: ignore[type-arg]
    from tests.service.conftest import example

    return example(name)


def _identification(poses: int) -> dict:  # type: ignore[type-arg]
    body = _example("identification.json")
    k = len(body["poses"])
    body["poses"] = [[x + 0.01 * (i // k) for x in body["poses"][i % k]] for i in range(poses)]
    body["measured"] = [body["measured"][i % k] for i in range(poses)]
    return body


def _transmission(points: int) -> dict:  # type: ignore[type-arg]
    import numpy as np

    th = np.linspace(0, 300, points)
    err = 0.05 * np.sin(0.9 * np.radians(th)) + 0.001 * np.cos(7 * th)
    return {
        "study": "transmission_error",
        "controller_deg": th.tolist(),
        "error_deg": err.tolist(),
        "error_std_deg": 0.01,
    }


HEAVY = [
    pytest.param(
        "positioning_accuracy",
        {
            "study": "positioning_accuracy",
            "robot": _chain(24),
            "joints": [10.0] * 24,
            "joint_std": [0.01] * 24,
            "monte_carlo": {"samples": 2_000_000, "seed": 0},
        },
        id="24-link-2M-samples",
    ),
    pytest.param(
        "precalibration",
        {"study": "precalibration", "monte_carlo": {"samples": 1_000_000, "seed": 0}},
        id="precalibration-1M-samples",
    ),
    pytest.param(
        "link_parameters",
        {
            **_example("link_parameters.json"),
            "estimator": "least_squares",
            "monte_carlo": {"samples": 2_000_000, "seed": 0},
        },
        id="link-parameters-least-squares-2M-samples",
    ),
    pytest.param(
        "pose_design",
        {
            **_example("pose_design.json"),
            "robot": _chain(24),
            "poses": 200,
            "candidates": {"count": 20_000, "seed": 0},
            "compare_poses": None,
        },
        id="pose-design-24-links-20000-candidates",
    ),
    pytest.param(
        "misalignment",
        {**_example("misalignment.json"), "workspace_maximum": {"starts": 200, "seed": 0}},
        id="misalignment-200-workspace-starts",
    ),
    pytest.param(
        "misalignment",
        {
            **_example("misalignment.json"),
            "path": {"end_joints": [60, 10, 60], "samples": 10_001},
            "workspace_maximum": None,
        },
        id="misalignment-10001-sample-path",
    ),
    pytest.param(
        "inverse_kinematics",
        {
            **_example("inverse_kinematics.json"),
            "target_joints": [
                [(7 * i) % 360 - 180, -90 + (i % 50), 90 - (i % 40), i % 30, 20 + i % 60, i % 90]
                for i in range(10_000)
            ],
        },
        id="inverse-kinematics-10000-targets",
    ),
    pytest.param("identification", _identification(2000), id="identification-2000-poses"),
    pytest.param("transmission_error", _transmission(100_000), id="transmission-100k-points"),
    pytest.param(  # the broad fuzz's case: least-squares draws at an 800 m radius
        "joint_orientation",
        {
            "study": "joint_orientation",
            "precalibration": {"study": "precalibration"},
            "axis": "y",
            "setup": {"phi_1": 0.0, "phi_2": 82.3, "phi_3": 33.9, "phi_5": 91.1, "R_p": 798452.2},
            "positions": 5,
            "estimator": "least_squares",
            "monte_carlo": {},
        },
        id="joint-orientation-least-squares-monte-carlo",
    ),
]


@pytest.mark.parametrize(("study", "body"), HEAVY)
def test_an_oversized_request_is_bounded_in_time_and_memory(
    one_worker: Server,
    study: str,
    body: dict,  # type: ignore[type-arg]
) -> None:
    assert one_worker.proc is not None
    before = _tree_rss(one_worker.proc.pid)
    peak = [before]
    done = threading.Event()

    def watch() -> None:
        while not done.wait(0.1):
            peak[0] = max(peak[0], _tree_rss(one_worker.proc.pid))  # type: ignore[union-attr]

    w = threading.Thread(target=watch)
    w.start()
    t0 = time.monotonic()
    try:
        with httpx.Client(base_url=one_worker.url, timeout=120) as c:
            r = c.post(f"/v1/studies/{study}/analyze", json=body)
    finally:
        done.set()
        w.join()
    elapsed = time.monotonic() - t0
    assert elapsed <= TIME_LIMIT_S + 2.0, elapsed
    assert r.status_code in (200, 413, 422, 504), r.text
    if r.status_code == 422:  # refused up front, or stopped at the time limit, naming the
        (error,) = r.json()["errors"]  # field that sized the work and the server's limit
        assert error["loc"]
        assert "CALDOE_MAX_WORK" in error["msg"] or "time limit" in error["msg"]
    elif r.status_code != 200:  # stopped at the time or memory limit, and says which
        assert "CALDOE_" in r.json()["detail"] or "time limit" in r.json()["detail"]
    assert peak[0] - before < 1024**3, (before, peak[0])


def _sweep_grid(n: int) -> dict:  # type: ignore[type-arg]
    body = _example("link_parameters.json")
    body["sweep"] = {
        "axes": [
            {"name": "R_1", "start": 300, "stop": 900, "num": n},
            {"name": "sweep", "start": 20, "stop": 90, "num": n},
        ]
    }
    return body


@pytest.mark.parametrize("n", [30, 100])
def test_a_long_sweep_stops_at_its_limit_and_health_never_waits(
    tmp_path_factory: pytest.TempPathFactory, n: int
) -> None:
    """Issue 28: a 30 x 30 link_parameters sweep ran on the HTTP process's event loop
    (health waited 20 s), a 100 x 100 one 330 s past a 10 s limit.  Now both answer by the
    limit plus the worker's grace, while health answers within a second throughout."""
    limit = 10.0
    s = Server(
        tmp_path_factory.mktemp("sweep") / "jobs.sqlite",
        _free_port(),
        CALDOE_REQUEST_TIME_LIMIT_S=str(limit),
    )
    s.start()
    try:
        s.wait_workers()
        with _health_probe(s.url, every=0.2) as latencies:
            t0 = time.monotonic()
            with httpx.Client(base_url=s.url, timeout=120) as c:
                r = c.post("/v1/studies/link_parameters/sweep", json=_sweep_grid(n))
            elapsed = time.monotonic() - t0
        assert r.status_code in (200, 422, 504), r.text
        if r.status_code != 200:
            assert "time limit" in r.text
        assert elapsed <= limit + 2.0, elapsed
        assert latencies and max(latencies) < 1.0, latencies
    finally:
        s.stop()


def test_health_answers_within_2_s_while_a_4_mb_body_is_parsed(one_worker: Server) -> None:
    """A 4 MB adjust body (60,000 readings) is checked off the event loop: health, polled
    meanwhile, answers within 2 s (2.85 s was measured with four busy loops, issue 40).
    ``.ci/run`` runs this file again with the cores busy."""
    import json
    import math
    from pathlib import Path

    from caldoe.optim.networks.observations_csv import read_observations

    examples = Path(__file__).resolve().parents[2] / "examples"
    body = json.loads((examples / "network_adjust.json").read_text())
    obs = read_observations((examples / "network_adjust.csv").read_text())
    one = [
        {
            "station": o.station,
            "target": o.target,
            "kind": o.kind,
            "value": math.degrees(o.value) if o.kind != "d" else o.value,  # type: ignore[arg-type]
        }
        for o in obs
    ]
    body["observations"] = (one * (60_000 // len(one) + 1))[:60_000]
    data = json.dumps(body).encode()
    assert len(data) > 4_000_000
    worst, stop = [0.0], threading.Event()

    def poll() -> None:
        with httpx.Client(base_url=one_worker.url, timeout=30) as c:
            while not stop.is_set():
                t = time.monotonic()
                assert c.get("/v1/health").status_code == 200
                worst[0] = max(worst[0], time.monotonic() - t)
                stop.wait(0.05)

    poller = threading.Thread(target=poll)
    poller.start()
    try:
        with httpx.Client(base_url=one_worker.url, timeout=120) as c:
            r = c.post(
                "/v1/studies/network/adjust",
                content=data,
                headers={"content-type": "application/json"},
            )
        assert r.status_code in (200, 422, 504), r.text[:300]  # a 4 s limit: it may stop
    finally:
        stop.set()
        poller.join(30)
    assert worst[0] < 2.0, f"health took {worst[0]:.2f} s"
