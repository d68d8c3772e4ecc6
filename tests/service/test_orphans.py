"""``caldoe serve`` killed outright takes its children with it, so it can start again on
the same port."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import psutil

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(port: int, db: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "CALDOE_DB_PATH": str(db), "CALDOE_WARM": "0"}
    env.pop("CALDOE_API_KEYS", None)
    env.pop("CALDOE_DASK_SCHEDULER", None)
    return subprocess.Popen(
        [str(BIN / "caldoe"), "serve", "--port", str(port), "--http-workers", "2"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _healthy(port: int, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=2).status_code == 200:
                return True
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    return False


def test_killing_serve_ends_its_children_and_the_port_can_be_served_again(
    tmp_path: Path,
) -> None:
    port = _free_port()
    first = _serve(port, tmp_path / "jobs.sqlite")
    second = None
    children: list[psutil.Process] = []
    try:
        assert _healthy(port, 120), "caldoe serve did not answer"
        # the HTTP workers, their local worker processes and any warm-up
        time.sleep(2.0)
        children = psutil.Process(first.pid).children(recursive=True)
        assert len(children) >= 2
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        gone, alive = psutil.wait_procs(children, timeout=30)
        assert not alive, f"still running: {[p.pid for p in alive]}"
        second = _serve(port, tmp_path / "jobs.sqlite")
        assert _healthy(port, 120), "a restart on the same port did not answer"
        assert second.poll() is None
    finally:
        for proc in (first, second):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(30)
        for p in children:  # nothing of ours left behind by a failure
            with contextlib.suppress(psutil.Error):
                p.kill()
