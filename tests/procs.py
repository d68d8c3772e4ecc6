"""Helpers for the tests of processes: a compiler that never finishes, finding processes
by a marker, busy cores, and waiting on a condition."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import psutil

#: A stand-in C compiler that starts a grandchild (as ``cc`` starts ``cc1``) and waits on
#: it: the sleep's odd length marks it among the machine's processes.
_SLOW_CC = "#!/bin/sh\nsleep {marker} &\nwait\n"


def slow_compiler(folder: Path) -> tuple[Path, str]:
    """Write a compiler that never finishes into ``folder``; its path and its marker."""
    marker = f"{4000 + uuid.uuid4().int % 1000}.{uuid.uuid4().int % 10**6:06d}"
    cc = folder / "slowcc"
    cc.write_text(_SLOW_CC.format(marker=marker))
    cc.chmod(0o755)
    return cc, marker


def marked(marker: str) -> list[psutil.Process]:
    """The processes whose command line holds ``marker``."""
    found = []
    for proc in psutil.process_iter(["cmdline"]):
        with contextlib.suppress(psutil.Error):
            if marker in " ".join(proc.info.get("cmdline") or []):
                found.append(proc)
    return found


def with_env_mark(mark: str) -> list[int]:
    """Pids of the processes whose environment holds ``CALDOE_TEST_MARK=mark`` (those that
    inherited a test's environment, however far down)."""
    needle = f"CALDOE_TEST_MARK={mark}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        with contextlib.suppress(OSError):
            if needle in (entry / "environ").read_bytes().split(b"\0"):
                pids.append(int(entry.name))
    return pids


def wait_until(check: Callable[[], object], timeout_s: float, every_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(every_s)
    return bool(check())


@contextlib.contextmanager
def busy_cores(n: int = 4, limit_s: float = 300.0) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``n`` busy-loop processes (in this session, so they share the scheduler's group
    with what the test starts), each ending by itself after ``limit_s`` at the latest."""
    loop = f"import time\nend = time.monotonic() + {limit_s}\nwhile time.monotonic() < end: pass"
    procs = [subprocess.Popen([sys.executable, "-c", loop]) for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()
