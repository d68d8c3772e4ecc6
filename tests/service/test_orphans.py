"""``caldoe serve`` killed outright takes its children with it, so it can start again on
the same port."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import psutil

from tests.procs import marked, slow_compiler, wait_until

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


def test_a_batch_piped_on_closes_its_pipe_when_it_exits_while_a_build_runs(
    tmp_path: Path,
) -> None:
    """``caldoe batch ... | cat`` ends with the batch (issue 28: a detached NLP build held
    the pipe for 83 s after the batch had exited)."""
    cc, marker = slow_compiler(tmp_path)
    batch = tmp_path / "one.json"
    batch.write_text(
        json.dumps(
            {
                "requests": [
                    {"action": "optimize", "study": "precalibration", "solver": {"starts": 1}}
                ]
            }
        )
    )
    env = {**os.environ, "CC": str(cc), "CALDOE_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen(
        [str(BIN / "caldoe"), "batch", str(batch), "--workers", "1", "--no-progress"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    eof: list[float] = []

    def read() -> None:
        assert proc.stdout is not None
        lines.extend(proc.stdout.read().splitlines())
        eof.append(time.monotonic())

    lines: list[bytes] = []
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert proc.wait(300) == 0
        exited = time.monotonic()
        reader.join(30)
        assert eof, "the batch's standard output was still open 30 s after it exited"
        assert eof[0] - exited < 5.0
        assert json.loads(lines[0])["status"] == "done"
        assert list((tmp_path / "cache").glob("nlp-*.log")), "no build was started"
        assert wait_until(lambda: not marked(marker), 10), "the build outlived its batch"
    finally:
        if proc.poll() is None:
            proc.kill()
        reader.join(10)
        if proc.stdout is not None:
            proc.stdout.close()
        for p in marked(marker):
            p.kill()
