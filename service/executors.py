"""Where batch items run: a local process pool (default) or an existing Dask cluster.

Both expose ``slots`` (how many items may run at once) and ``run(slot, action, request)``,
a blocking call that returns ``(ok, JSON text)`` and never raises for an item's own
failure.  The local pool gives each slot its own worker process: an item that outlives
the time limit, or that kills its worker, is failed with the reason and the worker is
restarted, so the rest of the job goes on.  Each worker runs one item at a time on one
thread, so no CasADi Function or Ipopt solver is ever used by two threads at once, and its
data segment is capped (``memory_mb``): a request that would need more fails with
``memory_limit`` instead of taking the machine.

:class:`SolvePool` is the same pool for the synchronous routes: a free slot or ``None``
(the caller answers 429), never a queue that grows.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import signal
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, Protocol

from service.worker import error_json, run_item
from service.worker_process import PROGRESS, READY, serve

_GRACE_S = 5.0
_SYNC_GRACE_S = 1.5
_START_S = 120.0  # a fresh worker imports numpy, CasADi and cvxpy: seconds on a busy machine
log = logging.getLogger("caldoe.executors")


#: Progress of an item's multistart: (starts done, starts planned, best objective, seconds).
ProgressFn = Callable[[int, int, float | None, float], None]


class Executor(Protocol):
    slots: int

    def run(
        self, slot: int, action: str, request_json: str, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]: ...

    def close(self) -> None: ...


def _dotted(fn: Callable[..., Any]) -> str:
    """``module:name`` of a worker target: the child imports it only once it ignores
    Ctrl-C (unpickling a function would import its module, the engine, before that)."""
    return f"{fn.__module__}:{fn.__qualname__}"


def _exit_cause(code: int | None) -> str:
    if code is None:
        return "exit code unknown"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"exit code {code}, killed by {signal.Signals(-code).name}"
    return f"exit code {code}"


class _Worker:
    def __init__(
        self, ctx: Any, target: Callable[..., tuple[bool, str]], memory_mb: int | None = None
    ) -> None:
        self._ctx = ctx
        self._target = target
        self._memory_mb = memory_mb
        self._proc: Any = None
        self._conn: Connection | None = None
        self._ready = False
        self._closing = False

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(
            target=serve, args=(child, _dotted(self._target), self._memory_mb), daemon=True
        )
        # A Ctrl-C while the child imports the engine must not kill it (service.worker_process):
        # the child starts with SIGINT blocked (a mask survives exec) and, when started from
        # the main thread (the only one that may set handlers), ignored too (a disposition
        # Python keeps).  The disposition is process-wide: a Ctrl-C that lands in those few
        # milliseconds of Process.start() on another of the parent's threads is lost.
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            self._proc.start()
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        child.close()
        self._conn = parent
        self._ready = False
        self._closing = False  # a pool closed and used again (an app's lifespan restarted)

    def ensure_started(self) -> None:
        if self._proc is None or not self._proc.is_alive():
            self._kill()
            self._start()

    def _kill(self) -> None:
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if proc is not None:
            proc.kill()
            proc.join(5)
        if conn is not None:
            conn.close()

    def call(
        self, msg: tuple[Any, ...], timeout: float, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]:
        self.ensure_started()
        conn, proc = self._conn, self._proc  # close() may clear them from another thread
        if conn is None or proc is None:
            return False, error_json("cancelled", "the pool was closed under this item")
        try:
            if not self._ready:
                if not conn.poll(_START_S):
                    self._kill()
                    return False, error_json(
                        "worker_crash", f"a worker process did not start in {_START_S:.0f} s"
                    )
                self._ready = conn.recv() == READY
            conn.send(msg)
            t_end = time.monotonic() + timeout
            while conn.poll(max(t_end - time.monotonic(), 0.0)):
                first, second = conn.recv()
                if first == PROGRESS:  # the item is still running: pass it on
                    if on_progress is not None:
                        on_progress(*second)
                    continue
                return bool(first), str(second)
        except (EOFError, OSError):
            if self._closing:
                return False, error_json("cancelled", "the pool was closed under this item")
            proc.join(2.0)  # reap it, so the exit code is known
            cause = _exit_cause(proc.exitcode)
            self._restart()
            log.error("a worker process died running a %s item (%s)", msg[0], cause)
            return False, error_json(
                "worker_crash", f"the worker process died ({cause}) while running this item"
            )
        log.warning("a %s item ran past %.0f s: its worker was stopped", msg[0], timeout)
        self._restart()
        return False, error_json(
            "time_limit", f"the item ran longer than {timeout:.0f} s and was stopped"
        )

    def _restart(self) -> None:
        """Replace a stopped worker at once: it loads the engine before the next item."""
        self._kill()
        if not self._closing:
            self._start()

    def close(self) -> None:
        self._closing = True
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.send(None)
        self._kill()


class LocalPool:
    """``workers`` processes, one per slot, started on first use.

    ``target`` is the function a worker runs per item (importable, as processes are
    spawned); tests use it to crash or hang a worker on purpose.
    """

    def __init__(
        self,
        workers: int,
        time_limit_s: float,
        target: Callable[..., tuple[bool, str]] = run_item,
        compiled: bool = False,
        memory_mb: int | None = None,
        grace_s: float = _GRACE_S,
        max_work: float | None = None,
    ) -> None:
        self.slots = workers
        self.time_limit_s = time_limit_s
        self.grace_s = grace_s
        self.max_work = max_work
        self.compiled = compiled
        ctx = mp.get_context("spawn")
        self._workers = [_Worker(ctx, target, memory_mb) for _ in range(workers)]
        self._locks = [threading.Lock() for _ in range(workers)]

    def warm(self) -> None:
        """Start every worker process now (they import the engine while the caller goes on)."""
        for lock, w in zip(self._locks, self._workers):
            with lock:
                w.ensure_started()

    def run(
        self, slot: int, action: str, request_json: str, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]:
        with self._locks[slot]:
            return self._workers[slot].call(
                (action, request_json, self.time_limit_s, self.compiled, self.max_work),
                self.time_limit_s + self.grace_s,
                on_progress,
            )

    def close(self) -> None:
        for w in self._workers:
            w.close()


class SolvePool:
    """Worker processes for the synchronous routes' heavy work (optimize, Monte Carlo,
    searches): :meth:`try_acquire` gives a free slot at once or ``None``.

    Free slots are a stack, so a lone caller keeps reusing the same warm worker (its built
    solvers stay cached there).
    """

    def __init__(
        self,
        workers: int,
        time_limit_s: float,
        *,
        compiled: bool = False,
        memory_mb: int | None = None,
        max_work: float | None = None,
        target: Callable[..., tuple[bool, str]] = run_item,
    ) -> None:
        # a synchronous caller waits: a solver call that ignores the deadline is stopped
        # within 1.5 s of it
        self._pool = LocalPool(
            workers,
            time_limit_s,
            target=target,
            compiled=compiled,
            memory_mb=memory_mb,
            grace_s=_SYNC_GRACE_S,
            max_work=max_work,
        )
        self.slots = workers
        self._free = list(range(workers - 1, -1, -1))
        self._guard = threading.Lock()

    def try_acquire(self) -> int | None:
        with self._guard:
            return self._free.pop() if self._free else None

    def release(self, slot: int) -> None:
        with self._guard:
            self._free.append(slot)

    def run(
        self, slot: int, action: str, request_json: str, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]:
        return self._pool.run(slot, action, request_json, on_progress)

    def warm(self) -> None:
        self._pool.warm()

    def close(self) -> None:
        self._pool.close()


class DaskPool:
    """Items as tasks on an existing Dask distributed cluster."""

    def __init__(
        self,
        address: str,
        time_limit_s: float,
        slots: int | None = None,
        compiled: bool = False,
        max_work: float | None = None,
    ) -> None:
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise RuntimeError(
                "Dask support needs the 'distributed' package: pip install 'caldoe[dask]'"
            ) from exc
        self.client = Client(address, set_as_default=False)
        threads = sum(self.client.nthreads().values()) or 1
        self.slots = slots or threads
        self.time_limit_s = time_limit_s
        self.compiled = compiled
        self.max_work = max_work

    def run(
        self, slot: int, action: str, request_json: str, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]:
        """Run one item as a task (progress is not streamed back from a Dask worker)."""
        from distributed import TimeoutError as DaskTimeout

        fut = self.client.submit(
            run_item,
            action,
            request_json,
            self.time_limit_s,
            self.compiled,
            self.max_work,
            pure=False,
        )
        try:
            ok, payload = fut.result(timeout=self.time_limit_s + _GRACE_S)
            return bool(ok), str(payload)
        except (DaskTimeout, TimeoutError):
            fut.cancel()
            return False, error_json("time_limit", "the item ran longer than the time limit")
        except Exception as exc:  # noqa: BLE001 - a lost worker or task is the item's failure
            return False, error_json("worker_crash", f"the Dask task failed: {exc!r}")

    def close(self) -> None:
        self.client.close()


def make_executor(
    *,
    workers: int,
    time_limit_s: float,
    dask: str | None,
    compiled: bool = False,
    memory_mb: int | None = None,
    max_work: float | None = None,
) -> Executor:
    """The local pool, or the Dask cluster at ``dask``."""
    if dask:
        return DaskPool(dask, time_limit_s, compiled=compiled, max_work=max_work)
    return LocalPool(
        workers, time_limit_s, compiled=compiled, memory_mb=memory_mb, max_work=max_work
    )
