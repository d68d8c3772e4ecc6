"""The child side of a local worker process (kept light: nothing heavy at import).

A spawned child imports its parent's main module and unpickles its target before running
it; had those imports (the engine: numpy, CasADi, cvxpy, seconds) met a Ctrl-C at the
terminal, the child would have died with a traceback and its item would have failed
falsely.  So the parent starts the child with SIGINT blocked (a mask survives exec), and
:func:`serve` ignores SIGINT before unblocking it, then imports the engine and the target
named ``module:function``.
"""

from __future__ import annotations

import contextlib
import importlib
import signal
import time
from multiprocessing.connection import Connection
from typing import Any

READY = "ready"
#: The signal that tells a worker to stop its item with what it has (its service stops).
STOP_SIGNAL = signal.SIGUSR1
PROGRESS = "progress"
PROGRESS_EVERY_S = 0.25  # at most four progress messages a second


def _data_segment_bytes() -> int | None:
    """This process's data segment now (``VmData``), or ``None`` where /proc has none."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmData:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _limit_memory(memory_mb: int | None) -> None:
    """Give this process ``memory_mb`` of data segment above what the loaded engine takes.

    The engine is imported first, so the cap measures what one request may add (numpy,
    CasADi and the solvers reserve a few hundred MiB of address space on import).
    """
    if not memory_mb:
        return
    import resource

    base = _data_segment_bytes()
    if base is None:
        return
    cap = base + int(memory_mb) * 1024 * 1024
    with contextlib.suppress(ValueError, OSError):  # a platform without RLIMIT_DATA
        resource.setrlimit(resource.RLIMIT_DATA, (cap, cap))


def serve(conn: Connection, target_path: str, memory_mb: int | None = None) -> None:
    """Worker process loop: ignore Ctrl-C, load the engine and the target, say ready, then
    one item at a time until the pipe closes (an item's clock starts once it is ready)."""
    # Ctrl-C at a terminal reaches the whole process group: the parent decides what an
    # interruption means, a worker dying under its item would be a false failure
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by the parent
    from caldoe.service.jobs.orphan import watch_parent

    watch_parent()  # a worker whose service was killed ends (its item is requeued)
    module, name = target_path.split(":")
    target: Any = getattr(importlib.import_module(module), name)
    import caldoe.service.actions  # noqa: F401 - load the engine before measuring or serving

    _limit_memory(memory_mb)
    from caldoe.optim import budget

    # the service is stopping: the running item answers with what it has, at once
    signal.signal(STOP_SIGNAL, lambda *_: budget.cut_deadline(time.monotonic()))
    try:
        conn.send(READY)
    except (BrokenPipeError, OSError):
        return
    last = [0.0]

    def progress(done: int, planned: int, best: float | None, elapsed: float) -> None:
        now = time.monotonic()
        if done < planned and now - last[0] < PROGRESS_EVERY_S:
            return
        last[0] = now
        with contextlib.suppress(BrokenPipeError, OSError):
            conn.send((PROGRESS, (done, planned, best, elapsed)))

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        budget.cut_deadline(None)
        try:
            conn.send(target(*msg, progress=progress))
        except (BrokenPipeError, OSError):
            return
