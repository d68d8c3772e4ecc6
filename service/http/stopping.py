"""The service's stop, as the app's pools hear of it: on SIGTERM (or Ctrl-C) the server
calls :func:`begin` before it drains its connections, and every running synchronous
request is told to answer by the stop grace (``CALDOE_STOP_GRACE_S``, 10 s by default):
with what it has (a partial design, a Monte Carlo stopped early), or a 503 with
Retry-After when it has nothing.  A runtime that kills a process 10 s after its SIGTERM
(Kubernetes' default grace is 30 s, Docker's 10 s) then never cuts an answer mid-write.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger("caldoe")

#: Seconds before the grace ends by which a running request is told to answer: its worker
#: stops within a second of being told, and the answer still has to reach its client.
ANSWER_MARGIN_S = 2.5

_hooks: list[Callable[[float], None]] = []
_lock = threading.Lock()
_began: list[float] = []


def on_stop(hook: Callable[[float], None]) -> Callable[[], None]:
    """Call ``hook(answer_by)`` (``time.monotonic()``) when the service stops; the
    returned function unregisters it (an app's lifespan ends)."""
    with _lock:
        _hooks.append(hook)

    def remove() -> None:
        with _lock:
            if hook in _hooks:
                _hooks.remove(hook)

    return remove


def answer_by(grace_s: float, now: float | None = None) -> float:
    """When the running requests must answer for the server to exit within ``grace_s``."""
    now = time.monotonic() if now is None else now
    return now + max(grace_s - ANSWER_MARGIN_S, grace_s / 2)


def begin(grace_s: float) -> None:
    """The service stops: tell every registered pool (once)."""
    with _lock:
        if _began:
            return
        _began.append(time.monotonic())
        hooks = list(_hooks)
    at = answer_by(grace_s)
    log.info("stopping: running requests answer within %.1f s", at - time.monotonic())
    for hook in hooks:
        try:
            hook(at)
        except Exception as exc:  # noqa: BLE001 - one pool's failure must not stop the rest
            log.error("cannot cut a pool's requests short: %s", exc)
