"""Where batch items run: a local process pool (default) or an existing Dask cluster.

Both expose ``slots`` (how many items may run at once) and ``run(slot, action, request)``,
a blocking call that returns ``(ok, JSON text)`` and never raises for an item's own
failure.  The local pool gives each slot its own worker process: an item that outlives
the time limit, or that kills its worker, is failed with the reason and the worker is
restarted, so the rest of the job goes on.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, Protocol

from service.worker import error_json, run_item

_GRACE_S = 5.0


class Executor(Protocol):
    slots: int

    def run(self, slot: int, action: str, request_json: str) -> tuple[bool, str]: ...

    def close(self) -> None: ...


def _serve(conn: Connection, target: Callable[..., tuple[bool, str]]) -> None:
    """Worker process loop: one item at a time until the pipe closes."""
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        try:
            conn.send(target(*msg))
        except (BrokenPipeError, OSError):
            return


class _Worker:
    def __init__(self, ctx: Any, target: Callable[..., tuple[bool, str]]) -> None:
        self._ctx = ctx
        self._target = target
        self._proc: Any = None
        self._conn: Connection | None = None

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_serve, args=(child, self._target), daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent

    def _kill(self) -> None:
        if self._proc is not None:
            self._proc.kill()
            self._proc.join(5)
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    def call(self, msg: tuple[str, str, float | None], timeout: float) -> tuple[bool, str]:
        if self._proc is None or not self._proc.is_alive():
            self._kill()
            self._start()
        assert self._conn is not None
        try:
            self._conn.send(msg)
            if self._conn.poll(timeout):
                ok, payload = self._conn.recv()
                return bool(ok), str(payload)
        except (EOFError, OSError):
            code = None
            if self._proc is not None:
                self._proc.join(2.0)  # reap it, so the exit code is known
                code = self._proc.exitcode
            self._kill()
            return False, error_json(
                "worker_crash",
                f"the worker process died (exit code {code}) while running this item",
            )
        self._kill()
        return False, error_json(
            "time_limit", f"the item ran longer than {timeout:.0f} s and was stopped"
        )

    def close(self) -> None:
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
    ) -> None:
        self.slots = workers
        self.time_limit_s = time_limit_s
        self.compiled = compiled
        ctx = mp.get_context("spawn")
        self._workers = [_Worker(ctx, target) for _ in range(workers)]
        self._locks = [threading.Lock() for _ in range(workers)]

    def run(self, slot: int, action: str, request_json: str) -> tuple[bool, str]:
        with self._locks[slot]:
            return self._workers[slot].call(
                (action, request_json, self.time_limit_s, self.compiled),
                self.time_limit_s + _GRACE_S,
            )

    def close(self) -> None:
        for w in self._workers:
            w.close()


class DaskPool:
    """Items as tasks on an existing Dask distributed cluster."""

    def __init__(
        self, address: str, time_limit_s: float, slots: int | None = None, compiled: bool = False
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

    def run(self, slot: int, action: str, request_json: str) -> tuple[bool, str]:
        from distributed import TimeoutError as DaskTimeout

        fut = self.client.submit(
            run_item, action, request_json, self.time_limit_s, self.compiled, pure=False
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
    *, workers: int, time_limit_s: float, dask: str | None, compiled: bool = False
) -> Executor:
    """The local pool, or the Dask cluster at ``dask``."""
    if dask:
        return DaskPool(dask, time_limit_s, compiled=compiled)
    return LocalPool(workers, time_limit_s, compiled=compiled)
