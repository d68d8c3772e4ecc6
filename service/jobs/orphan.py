"""Children that end with their parent.

``caldoe serve`` starts HTTP worker processes (``--http-workers``), local worker processes
and a warm-up process.  If it is killed (SIGKILL, an OOM kill), nothing tells them, and
they would keep serving the port, so a restart fails with "Address already in use".  Each
child therefore watches its parent's pid: once the parent is gone (the child is reparented),
it ends.  A polling thread rather than Linux's parent-death signal, which fires when the
parent *thread* that started the child exits, and pool workers are started from threads
that come and go.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable

#: How often a child looks for its parent (seconds).
POLL_S = 0.5
#: The environment variable naming the pid of ``caldoe serve`` for its HTTP workers.
PARENT_ENV = "CALDOE_PARENT_PID"


def _exit_now() -> None:
    os._exit(0)


def terminate_gracefully(grace_s: float = 10.0) -> Callable[[], None]:
    """An ``on_orphan`` that sends this process SIGTERM (uvicorn shuts down cleanly: the
    dispatcher stops, the pools close) and exits hard if that takes over ``grace_s``."""

    def end() -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(grace_s)
        os._exit(0)

    return end


def watch_parent(parent_pid: int | None = None, on_orphan: Callable[[], None] = _exit_now) -> None:
    """Call ``on_orphan`` (default: exit at once) in a daemon thread once the process that
    was this one's parent (``parent_pid``, default the current parent) is gone."""
    parent = os.getppid() if parent_pid is None else parent_pid
    if os.getppid() != parent:  # already gone before the watch started
        on_orphan()
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(POLL_S)
        on_orphan()

    threading.Thread(target=watch, name="caldoe-orphan-watch", daemon=True).start()


def watch_serve_parent() -> None:
    """In an HTTP worker of a multi-process ``caldoe serve``: shut down once it is gone."""
    given = os.environ.get(PARENT_ENV)
    if given and given.isdigit() and int(given) != os.getpid():  # not the one-process serve
        watch_parent(int(given), terminate_gracefully())
