"""What a new user meets first, on a machine that is not idle (issue 24): the README's
``caldoe serve`` answers while other work holds both cores, stops whole on SIGTERM, and
a server that cannot start says why and exits 3 at once instead of restarting workers."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx

from tests.procs import busy_cores, marked, slow_compiler, wait_until, with_env_mark

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _env(tmp: Path, **extra: str) -> dict[str, str]:
    env = {**os.environ, "CALDOE_CACHE_DIR": str(tmp / "cache"), **extra}
    for name in ("CALDOE_API_KEYS", "CALDOE_DASK_SCHEDULER", "CALDOE_HTTP_WORKERS"):
        env.pop(name, None)
    return env


def _healthy(port: int) -> bool:
    try:
        return httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=5).status_code == 200
    except httpx.HTTPError:
        return False


def test_default_serve_answers_with_the_cores_busy_and_sigterm_leaves_nothing(
    tmp_path: Path,
) -> None:
    """The README's serve (one HTTP process, warm-up on) with four busy loops on two
    cores; then SIGTERM (with a warm-up build compiling, where the machine let it get
    that far): 15 s later no process that inherited its environment is left (HTTP,
    workers, warm-up, builder, compiler)."""
    cc, marker = slow_compiler(tmp_path)
    mark = uuid.uuid4().hex
    port = _free_port()
    env = _env(tmp_path, CC=str(cc), CALDOE_TEST_MARK=mark)
    log = (tmp_path / "serve.log").open("w")
    serve = None
    try:
        with busy_cores(4):
            t0 = time.monotonic()
            serve = subprocess.Popen(
                [str(BIN / "caldoe"), "serve", "--port", str(port), "--db", str(tmp_path / "j")],
                env=env,
                stdout=log,
                stderr=log,
                cwd=tmp_path,
            )
            up = wait_until(lambda: _healthy(port) or serve.poll() is not None, 90, 0.5)
            took = time.monotonic() - t0
            assert up and serve.poll() is None, (tmp_path / "serve.log").read_text()
        print(f"health answered {took:.1f} s after the start, four busy loops running")
        assert "ready: http://127.0.0.1" in (tmp_path / "serve.log").read_text()
        # the warm-up (lowest priority) reaches its first build once the loops are gone; on a
        # machine busy with other work it may not in a minute (the builds' own ending with
        # their owner is tests/optim/design/test_build_lifecycle.py's), so it is not required,
        # and 20 s is all it is given (an idle machine starts it in a few)
        building = wait_until(lambda: marked(marker), 20, 0.5)
        print(f"a warm-up build was {'compiling' if building else 'not yet compiling'}")
        assert len(with_env_mark(mark)) >= 4  # the server, its workers, the warm-up, ...
        serve.send_signal(signal.SIGTERM)
        serve.wait(15)
        assert wait_until(lambda: not with_env_mark(mark), 15, 0.5), [
            " ".join(psutil_cmd(p)) for p in with_env_mark(mark)
        ]
        text = (tmp_path / "serve.log").read_text()
        assert "stopped" in text and "Traceback" not in text
        assert not list((tmp_path / "cache").glob(".build-*"))  # no half-written folder
    finally:
        if serve is not None and serve.poll() is None:
            serve.kill()
        for pid in with_env_mark(mark):
            os.kill(pid, signal.SIGKILL)
        log.close()


def psutil_cmd(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
    except OSError:
        return [str(pid)]


def _serve_fails(argv: list[str], tmp_path: Path) -> tuple[int, str, float]:
    t0 = time.monotonic()
    done = subprocess.run(
        [str(BIN / "caldoe"), "serve", "--no-warm", *argv],
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    return done.returncode, done.stderr, time.monotonic() - t0


def test_a_job_store_that_cannot_be_opened_is_said_once_and_exits_3(tmp_path: Path) -> None:
    for workers in ("1", "2"):
        code, err, _ = _serve_fails(
            [
                "--port",
                str(_free_port()),
                "--db",
                "/proc/none/jobs.sqlite",
                "--http-workers",
                workers,
            ],
            tmp_path,
        )
        assert code == 3
        assert "cannot serve: cannot open the job store /proc/none/jobs.sqlite" in err
        assert "Traceback" not in err


def test_a_port_in_use_is_said_and_exits_3(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        for workers in ("1", "2"):
            code, err, _ = _serve_fails(
                ["--port", str(port), "--db", str(tmp_path / "j"), "--http-workers", workers],
                tmp_path,
            )
            assert code == 3, err
            assert "address already in use" in err.lower()
            assert "Traceback" not in err
