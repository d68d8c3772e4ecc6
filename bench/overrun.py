"""How far past its time limit a synchronous request answers when the cores are busy.

Starts the README's ``caldoe serve`` with ``CALDOE_REQUEST_TIME_LIMIT_S`` set, holds both
cores with four busy-loop processes in the server's session (``sched_autogroup`` would
otherwise give the server half the machine whatever the loops do), then sends requests
that cannot finish in the limit, one at a time, each to a fresh and to a warm worker:

* a 30 x 30 link_parameters sweep (its points stop at the deadline);
* a link_parameters optimize with 200 starts, the most a request may plan (its best start
  so far, ``time_limit``);
* a point analysis with 2,000,000 Monte Carlo draws (chunked, stopped at the deadline).

Prints each answer's status and its time from sending to the last byte, minus the limit
(the goal: at most 2 s), and the worst of them.

Run: ``python bench/overrun.py [--limit S] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
LINK = json.loads((ROOT / "examples" / "link_parameters.json").read_text())
POINT = json.loads((ROOT / "examples" / "point.json").read_text())

CASES = {
    "sweep 30x30": (
        "link_parameters/sweep",
        {
            **LINK,
            "sweep": {
                "axes": [
                    {"name": "R_1", "start": 200, "stop": 1200, "num": 30},
                    {"name": "X_c1", "start": -1000, "stop": 1000, "num": 30},
                ]
            },
        },
    ),
    "optimize 200 starts": (
        "link_parameters/optimize",
        {**LINK, "solver": {"starts": 200, "agree": 0}},
    ),
    "monte carlo 2e6": (
        "point/analyze",
        {**POINT, "monte_carlo": {"samples": 2_000_000, "seed": 1}},
    ),
}
BUSY = "while True: pass"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=float, default=10.0, help="the request time limit, s")
    ap.add_argument("--rounds", type=int, default=2, help="times each case is sent")
    args = ap.parse_args()
    port, tmp = _port(), tempfile.mkdtemp(prefix="caldoe-overrun-")
    env = {
        **os.environ,
        "CALDOE_DB_PATH": f"{tmp}/jobs.sqlite",
        "CALDOE_REQUEST_TIME_LIMIT_S": str(args.limit),
    }
    # the server and the loops in one session: the loops compete with the server for real
    starter = (
        "import os, subprocess, sys; os.setsid(); "
        f"[subprocess.Popen([sys.executable, '-c', {BUSY!r}]) for _ in range(4)]; "
        "os.execv(sys.executable, [sys.executable, '-m', 'caldoe', 'serve', "
        f"'--port', '{port}'])"
    )
    server = subprocess.Popen([sys.executable, "-c", starter], env=env, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        t0 = time.monotonic()
        while True:
            try:
                if httpx.get(f"{url}/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.5)
            if time.monotonic() - t0 > 300:
                raise SystemExit("the server did not answer in 300 s")
        print(f"server up in {time.monotonic() - t0:.1f} s with the cores busy")
        worst = -1e9
        for rnd in range(args.rounds):
            for name, (route, body) in CASES.items():
                t = time.monotonic()
                r = httpx.post(f"{url}/v1/studies/{route}", json=body, timeout=args.limit + 120)
                took = time.monotonic() - t
                status = r.json().get("status") or r.json().get("complete") or r.status_code
                over = took - args.limit
                worst = max(worst, over)
                print(f"round {rnd + 1} {name:22s} HTTP {r.status_code} {status!s:12s} "
                      f"{took:6.2f} s, limit {over:+.2f} s")  # fmt: skip
        print(f"worst: limit {worst:+.2f} s (goal <= +2 s)")
    finally:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


if __name__ == "__main__":
    main()
