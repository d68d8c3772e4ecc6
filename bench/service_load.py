"""REST latency and batch throughput, measured in one run on loopback.

Prints analyze latency p50/p99 and requests per second at concurrency 1 and 16 against a
real ``caldoe serve`` (goals: p99 under 20 ms at concurrency 16, at least 500 requests per
second), the mixed analyze + optimize load (goal: no failure but 429) with the optimize
throughput, and the batch throughput of the local process pool against serial execution
(goal: a speed-up of at least 1.7 on this 2-core machine).

The load comes from ``wrk`` when it is installed (``apt-get install wrk``: a C client that
leaves the two cores to the server), else from httpx in this process.

Run: ``python bench/service_load.py [--requests N] [--items M] [--seconds S]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from caldoe.service.jobs.batch import run_local
from caldoe.service.jobs.executors import LocalPool
from caldoe.service.jobs.worker import run_item

ROOT = Path(__file__).resolve().parents[1]
REQUEST = json.loads((ROOT / "examples" / "precalibration.json").read_text())


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start(port: int, db: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, CALDOE_DB_PATH=str(db))
    proc = subprocess.Popen(
        [sys.executable, "-m", "caldoe.service.cli", "serve", "--port", str(port)],
        env=env,
        start_new_session=True,
        stderr=subprocess.DEVNULL,
    )
    for _ in range(300):
        try:
            httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=1)
            return proc
        except httpx.HTTPError:
            time.sleep(0.1)
    raise SystemExit("server did not start")


def _stats(lat: list[float], wall: float) -> str:
    a = np.array(lat) * 1000
    return (
        f"p50 {np.percentile(a, 50):6.2f} ms  p99 {np.percentile(a, 99):6.2f} ms  "
        f"{len(a) / wall:7.0f} req/s"
    )


def sequential(url: str, n: int) -> str:
    lat = []
    with httpx.Client(base_url=url) as c:
        t0 = time.perf_counter()
        for _ in range(n):
            t = time.perf_counter()
            c.post("/v1/studies/precalibration/analyze", json=REQUEST).raise_for_status()
            lat.append(time.perf_counter() - t)
        wall = time.perf_counter() - t0
    return _stats(lat, wall)


async def concurrent(url: str, n: int, conc: int) -> str:
    lat: list[float] = []
    limits = httpx.Limits(max_connections=conc, max_keepalive_connections=conc)
    async with httpx.AsyncClient(base_url=url, limits=limits) as c:

        async def worker(k: int) -> None:
            for _ in range(k):
                t = time.perf_counter()
                r = await c.post("/v1/studies/precalibration/analyze", json=REQUEST)
                r.raise_for_status()
                lat.append(time.perf_counter() - t)

        t0 = time.perf_counter()
        await asyncio.gather(*(worker(n // conc) for _ in range(conc)))
        wall = time.perf_counter() - t0
    return _stats(lat, wall)


_WRK_SCRIPT = """
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
wrk.body = [[%s]]
"""


def with_wrk(url: str, conc: int, seconds: float) -> str:
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as fh:
        fh.write(_WRK_SCRIPT % json.dumps(REQUEST))
    out = subprocess.run(
        [
            "wrk",
            "-t1",
            f"-c{conc}",
            f"-d{int(seconds)}s",
            "--latency",
            "-s",
            fh.name,
            f"{url}/v1/studies/precalibration/analyze",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    os.unlink(fh.name)

    def ms(tag: str) -> float:
        m = re.search(rf"{tag}\s+([\d.]+)(us|ms|s)", out)
        if not m:
            return float("nan")
        return float(m.group(1)) * {"us": 1e-3, "ms": 1.0, "s": 1e3}[m.group(2)]

    rate = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))  # type: ignore[union-attr]
    errors = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    bad = f", {errors.group(1)} non-2xx" if errors else ""
    return f"p50 {ms('50%'):6.2f} ms  p99 {ms('99%'):6.2f} ms  {rate:7.0f} req/s (wrk{bad})"


async def mixed(url: str, seconds: float, analyzers: int = 16, optimizers: int = 8) -> str:
    """Analyze clients beside optimize clients (the load that once crashed the workers):
    counts every outcome; 429 is the only refusal allowed."""
    counts: dict[str, int] = {}
    lat: dict[str, list[float]] = {"analyze": [], "optimize": []}
    limits = httpx.Limits(max_connections=analyzers + optimizers)
    t_end = time.perf_counter() + seconds
    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=120) as c:

        async def worker(action: str) -> None:
            while time.perf_counter() < t_end:
                t = time.perf_counter()
                try:
                    r = await c.post(f"/v1/studies/precalibration/{action}", json=REQUEST)
                    key = f"{action} {r.status_code}"
                    if r.status_code == 200:
                        lat[action].append(time.perf_counter() - t)
                    elif r.status_code == 429:
                        await asyncio.sleep(0.02)
                except httpx.HTTPError as exc:
                    key = f"{action} {type(exc).__name__}"
                counts[key] = counts.get(key, 0) + 1

        await asyncio.gather(
            *(worker("analyze") for _ in range(analyzers)),
            *(worker("optimize") for _ in range(optimizers)),
        )
    failures = sum(n for k, n in counts.items() if not k.endswith((" 200", " 429")))
    a = np.array(lat["analyze"]) * 1000
    return (
        f"{failures} failures; analyze p50 {np.percentile(a, 50):.2f} ms p99 "
        f"{np.percentile(a, 99):.2f} ms; optimize {len(lat['optimize']) / seconds:.1f}/s "
        f"answered; outcomes {dict(sorted(counts.items()))}"
    )


def batch(items: int) -> tuple[float, float]:
    reqs = [
        (
            f"i{i}",
            "optimize",
            json.dumps({**REQUEST, "setup": {**REQUEST["setup"], "X1": -200 + 10 * i}}),
        )
        for i in range(items)
    ]
    t0 = time.perf_counter()
    for _cid, action, req in reqs:
        run_item(action, req, None)
    serial = time.perf_counter() - t0
    pool = LocalPool(2, 600.0)
    try:
        run_local(reqs[:2], pool, lambda line, ok: None)  # start the workers first
        t0 = time.perf_counter()
        run_local(reqs, pool, lambda line, ok: None)
        pooled = time.perf_counter() - t0
    finally:
        pool.close()
    return items / serial, items / pooled


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--requests", type=int, default=1600)
    ap.add_argument("--items", type=int, default=60)
    ap.add_argument("--seconds", type=float, default=10.0, help="duration of a wrk run")
    args = ap.parse_args()
    port = _port()
    with tempfile.TemporaryDirectory() as tmp:
        proc = _start(port, Path(tmp) / "jobs.sqlite")
        url = f"http://127.0.0.1:{port}"
        try:
            sequential(url, 200)  # warm up every server process
            print("analyze, pre-calibration of the thesis lab, loopback, `caldoe serve` defaults")
            if shutil.which("wrk"):
                for conc in (1, 16):
                    print(f"  concurrency {conc:2d}: {with_wrk(url, conc, args.seconds)}")
            else:
                print(f"  concurrency  1: {sequential(url, args.requests // 4)} (httpx)")
                print(
                    f"  concurrency 16: {asyncio.run(concurrent(url, args.requests, 16))} "
                    "(httpx, sharing the cores with the server)"
                )
            print(
                f"mixed load, 16 analyze + 8 optimize clients for {args.seconds:.0f} s: "
                f"{asyncio.run(mixed(url, args.seconds))}"
            )
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(15)
    serial, pooled = batch(args.items)
    print(
        f"batch of {args.items} optimize items: serial {serial:.1f} items/s, local pool of 2 "
        f"{pooled:.1f} items/s, speed-up {pooled / serial:.2f} (goal >= 1.7)"
    )
    print("goals: p99 < 20 ms at concurrency 16; >= 500 analyze requests per second")


if __name__ == "__main__":
    main()
