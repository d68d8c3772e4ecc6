"""Where batch items run: a local process pool (default) or an existing Dask cluster.

Both expose ``slots`` (how many items may run at once: for Dask the cluster's live thread
count), ``state()`` (what health reports) and ``run(slot, action, request)``, a blocking
call that returns ``(ok, JSON text)`` and never raises for an item's own failure; it
raises :class:`ItemLost` when the executor lost the item (a Dask scheduler gone), which
the caller requeues.  The local pool gives each slot its own worker process: an item that outlives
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
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any, Protocol

from caldoe.service.jobs.worker import error_json, run_item
from caldoe.service.jobs.worker_process import PROGRESS, READY, STOP_SIGNAL, serve
from caldoe.service.problems import LONGER, require_dask

_GRACE_S = 5.0
_SYNC_GRACE_S = 1.0
_START_S = 120.0  # a fresh worker imports numpy, CasADi and cvxpy: seconds on a busy machine
log = logging.getLogger("caldoe.executors")


#: Progress of an item's multistart: (starts done, starts planned, best objective, seconds).
ProgressFn = Callable[[int, int, float | None, float], None]


class Executor(Protocol):
    @property
    def slots(self) -> int: ...

    def state(self) -> dict[str, Any]: ...

    def run(
        self, slot: int, action: str, request_json: str, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]: ...

    def close(self) -> None: ...


def start_slot_threads(
    threads: list[threading.Thread], slots: int, target: Callable[[int], None], name: str
) -> list[threading.Thread]:
    """Start ``target(k)`` in a daemon thread for each slot ``k < slots`` that ``threads``
    has none for yet (a Dask cluster's slots grow as workers join); appends them to
    ``threads`` and returns the new ones."""
    new = []
    for k in range(len(threads), slots):
        t = threading.Thread(target=target, args=(k,), name=f"{name}-{k}", daemon=True)
        t.start()
        new.append(t)
    threads.extend(new)
    return new


def _dotted(fn: Callable[..., Any]) -> str:
    """``module:name`` of a worker target: the child imports it only once it ignores
    Ctrl-C (unpickling a function would import its module, the engine, before that)."""
    return f"{fn.__module__}:{fn.__qualname__}"


def _late(limit_s: float | None, why: str) -> str:
    """The error document of an item that ran out of time before it had an answer."""
    shown = f"{limit_s:.0f} s" if limit_s is not None else "its time limit"
    return error_json(
        "time_limit",
        f"the request ran past its time limit of {shown} ({why}) and was stopped; {LONGER}",
    )


def answer_margin(left_s: float) -> float:
    """How long before a synchronous request's deadline its work is told to stop: the
    last loop's overrun past a check and the answer's way back (its serialisation, the
    pipe, the HTTP process) take over a second on a machine whose cores are busy (measured:
    1.5 s past a 10 s limit with four busy loops, more with a second test file beside
    them).  20 % of what is left, 0.5 s to 3 s."""
    return min(max(0.2 * left_s, 0.5), 3.0) if left_s > 1.0 else 0.0


def _exit_cause(code: int | None) -> str:
    if code is None:
        return "exit code unknown"
    if code < 0:
        with contextlib.suppress(ValueError):
            return f"exit code {code}, killed by {signal.Signals(-code).name}"
    return f"exit code {code}"


class _Worker:
    def __init__(
        self,
        ctx: Any,
        target: Callable[..., tuple[bool, str]],
        memory_mb: int | None = None,
        margin: bool = False,
    ) -> None:
        self._margin = margin  # a synchronous caller's: stop the work before its deadline
        self._ctx = ctx
        self._target = target
        self._memory_mb = memory_mb
        self._proc: Any = None
        self._conn: Connection | None = None
        self._ready = False
        self._closing = False
        self._lifecycle = threading.Lock()  # starts and stops, from a caller or a restart
        #: When the service stops: the item running is told to answer by then (a partial
        #: answer), and is cancelled ``grace_s`` after it (:meth:`stop_by`).
        self._stop_at: float | None = None

    def stop_by(self, at: float) -> None:
        """Cut the running (and any later) item's deadline to ``at`` (``time.monotonic()``)."""
        self._stop_at = at if self._stop_at is None else min(self._stop_at, at)

    def _start(self) -> None:
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(
            target=serve, args=(child, _dotted(self._target), self._memory_mb), daemon=True
        )
        # A Ctrl-C while the child imports the engine must not kill it (jobs.worker_process):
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

    def poll_ready(self) -> bool:
        """Whether this worker has said it is ready (reads its word if it has come)."""
        conn = self._conn
        if self._ready or conn is None:
            return self._ready
        with contextlib.suppress(EOFError, OSError):
            if conn.poll(0):
                self._ready = conn.recv() == READY
        return self._ready

    def ensure_started(self) -> None:
        with self._lifecycle:
            if self._proc is None or not self._proc.is_alive():
                self._kill()
                self._start()

    def _detach(self) -> tuple[Any, Connection | None]:
        """This worker's process and pipe, which it forgets."""
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        return proc, conn

    def _kill(self) -> None:
        proc, conn = self._detach()
        if proc is not None:
            proc.kill()
            proc.join(5)
        if conn is not None:
            conn.close()

    def call(
        self,
        msg: tuple[Any, ...],
        deadline: float | None,
        grace_s: float,
        on_progress: ProgressFn | None = None,
    ) -> tuple[bool, str]:
        """Run ``msg`` (``action, request, time limit, ...``) by ``deadline``
        (``time.monotonic()``), the worker's start included, and stop the worker ``grace_s``
        past it if it has not answered.  The work is given what is left (at least nothing:
        an optimize then answers at once with its partial ``time_limit`` status).  Without
        a deadline (a batch item) the limit counts from when the worker is ready."""
        self.ensure_started()
        conn, proc = self._conn, self._proc  # close() may clear them from another thread
        if conn is None or proc is None:
            return False, error_json("cancelled", "the pool was closed under this item")
        limit = float(msg[2]) if msg[2] is not None else None
        try:
            if not self._ready:
                # a fresh worker loads the engine: seconds, more on a busy machine
                start_by = time.monotonic() + _START_S
                if deadline is not None:
                    start_by = min(start_by, deadline + grace_s)
                if not conn.poll(max(start_by - time.monotonic(), 0.0)):
                    if deadline is not None and time.monotonic() >= deadline:
                        # the service's fault, not the request's: say so, and when to retry
                        return False, error_json(
                            "worker_starting",
                            "every worker process free for this request was still starting "
                            "(one stopped by an earlier request is being replaced); retry in "
                            "a few seconds",
                        )
                    self._kill()
                    return False, error_json(
                        "worker_crash", f"a worker process did not start in {_START_S:.0f} s"
                    )
                self._ready = conn.recv() == READY
            if deadline is None:
                deadline = time.monotonic() + (limit if limit is not None else 1e9)
                margin = 0.0
            else:  # the work stops early enough that its answer reaches the caller in time
                margin = answer_margin(deadline - time.monotonic()) if self._margin else 0.0
            left = max(deadline - time.monotonic() - margin, 1e-6)  # a limit must be positive
            conn.send((msg[0], msg[1], left if limit is not None else None, *msg[3:]))
            t_end = max(deadline, time.monotonic()) + grace_s
            told = False
            while True:
                stop_at = self._stop_at
                if stop_at is not None and not told and time.monotonic() >= stop_at:
                    told = True  # the service stops: answer with what you have, now
                    with contextlib.suppress(OSError):
                        os.kill(proc.pid, STOP_SIGNAL)
                end = t_end if stop_at is None else min(t_end, max(stop_at, 0.0) + grace_s)
                wait = end - time.monotonic()
                if wait <= 0:
                    break
                if not conn.poll(min(wait, 0.1)):
                    continue
                first, second = conn.recv()
                if first == PROGRESS:  # the item is still running: pass it on
                    if on_progress is not None:
                        on_progress(*second)
                    continue
                return bool(first), str(second)
            if told:  # stopped for the service's stop, with no answer in its grace
                self._restart()
                return False, error_json(
                    "cancelled", "the service is stopping; this request was cut short: retry"
                )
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
        log.warning("a %s item ran past its deadline: its worker was stopped", msg[0])
        self._restart()
        return False, _late(limit, "the work did not stop at the limit")

    def _restart(self) -> None:
        """Stop the worker now and replace it in the background: the reaping (a large
        process's memory takes a while to free on a busy machine) and the new worker's
        start (it loads the engine) delay neither the answer of the item that stopped it
        nor the next item's wait for the slot beyond its own start."""
        with self._lifecycle:
            proc, conn = self._detach()
            if proc is not None:
                proc.kill()
        threading.Thread(
            target=self._replace, args=(proc, conn), name="caldoe-worker-restart", daemon=True
        ).start()

    def _replace(self, old: Any, conn: Connection | None) -> None:
        if old is not None:
            old.join(5)
        if conn is not None:
            conn.close()
        with self._lifecycle:
            if not self._closing and self._proc is None:
                self._start()

    def close(self) -> None:
        self._closing = True
        with self._lifecycle:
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
        margin: bool = False,
    ) -> None:
        self.slots = workers
        self.time_limit_s = time_limit_s
        self.grace_s = grace_s
        self.max_work = max_work
        self.compiled = compiled
        ctx = mp.get_context("spawn")
        self._workers = [_Worker(ctx, target, memory_mb, margin) for _ in range(workers)]
        self._locks = [threading.Lock() for _ in range(workers)]

    def state(self) -> dict[str, Any]:
        return {"kind": "local", "connected": True, "workers": self.slots, "slots": self.slots}

    def warm(self) -> None:
        """Start every worker process now (they import the engine while the caller goes on)."""
        for lock, w in zip(self._locks, self._workers):
            with lock:
                w.ensure_started()

    def worker_ready(self, slot: int) -> bool:
        """Whether ``slot``'s worker has loaded the engine (the slot must be free)."""
        return self._workers[slot].poll_ready()

    def ready(self) -> int:
        """How many workers have loaded the engine (a busy one counts: it is running an
        item).  Never waits."""
        count = 0
        for lock, w in zip(self._locks, self._workers):
            if not lock.acquire(blocking=False):
                count += 1
                continue
            try:
                count += w.poll_ready()
            finally:
                lock.release()
        return count

    def run(
        self,
        slot: int,
        action: str,
        request_json: str,
        on_progress: ProgressFn | None = None,
        deadline: float | None = None,
    ) -> tuple[bool, str]:
        """Run one item in ``slot``'s worker by ``deadline`` (``time.monotonic()``: a
        synchronous request's arrival plus the limit, whatever the worker's start takes of
        it); without one (a batch item), within the time limit from its worker's start."""
        with self._locks[slot]:
            return self._workers[slot].call(
                (action, request_json, self.time_limit_s, self.compiled, self.max_work),
                deadline,
                self.grace_s,
                on_progress,
            )

    def stop_by(self, at: float) -> None:
        """Tell every worker's running item to answer by ``at`` (the service stops)."""
        for w in self._workers:
            w.stop_by(at)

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
        # within 1 s of it (the answer then still reaches its client by limit + 2 s when
        # the cores are busy: 0.6 s was measured from the stop to the client)
        self._pool = LocalPool(
            workers,
            time_limit_s,
            target=target,
            compiled=compiled,
            memory_mb=memory_mb,
            grace_s=_SYNC_GRACE_S,
            max_work=max_work,
            margin=True,
        )
        self.slots = workers
        self._free = list(range(workers - 1, -1, -1))
        self._guard = threading.Lock()

    def try_acquire(self) -> int | None:
        """A free slot, one whose worker has loaded the engine first (a worker stopped by
        an earlier request is being replaced: its start would take this request's time)."""
        with self._guard:
            if not self._free:
                return None
            for i in range(len(self._free) - 1, -1, -1):  # the stack's top first
                if self._pool.worker_ready(self._free[i]):
                    return self._free.pop(i)
            return self._free.pop()

    def release(self, slot: int) -> None:
        with self._guard:
            self._free.append(slot)

    def run(
        self,
        slot: int,
        action: str,
        request_json: str,
        on_progress: ProgressFn | None = None,
        deadline: float | None = None,
    ) -> tuple[bool, str]:
        return self._pool.run(slot, action, request_json, on_progress, deadline)

    def warm(self) -> None:
        self._pool.warm()

    def ready(self) -> int:
        return self._pool.ready()

    def stop_by(self, at: float) -> None:
        self._pool.stop_by(at)

    def close(self) -> None:
        self._pool.close()


def _dask_task(
    target: Callable[..., tuple[bool, str]], started: str, *args: Any
) -> tuple[bool, str]:
    """What a Dask worker runs: note that the item started (its time limit counts from
    here, not from its submission: a task assigned to a busy worker waits in its queue),
    then run it."""
    from distributed import Variable

    with contextlib.suppress(Exception):  # no note: the client counts from a later poll
        Variable(started).set(time.time())
    return target(*args)


class ItemLost(Exception):
    """The executor lost the item before it had an answer of its own (the Dask scheduler
    went away with its future): the caller puts it back in the queue."""


#: Dask connection backoff: first wait, longest wait (seconds).
_BACKOFF_S = (0.5, 10.0)


class DaskPool:
    """Items as tasks on an existing Dask distributed cluster, surviving the cluster.

    A watcher thread keeps one client connected: it connects in the background (the
    service starts and answers while the scheduler is down), reconnects with exponential
    backoff when the scheduler is lost, and follows the cluster's live thread count, which
    is :attr:`slots` (0 while disconnected, so nothing is claimed then).  An item whose
    future is lost with the scheduler raises :class:`ItemLost` (it goes back to the queue);
    an item's time limit counts from when a worker starts it, not from its submission.
    """

    def __init__(
        self,
        address: str,
        time_limit_s: float,
        slots: int | None = None,
        compiled: bool = False,
        max_work: float | None = None,
        *,
        connect_timeout_s: float = 5.0,
        watch_interval_s: float = 1.0,
        target: Callable[..., tuple[bool, str]] = run_item,
    ) -> None:
        require_dask()
        self.address = address
        self.time_limit_s = time_limit_s
        self.compiled = compiled
        self.max_work = max_work
        self._fixed_slots = slots
        self._target = target  # importable on the workers; tests misbehave on purpose
        self._connect_timeout_s = connect_timeout_s
        self._interval = watch_interval_s
        self._client: Any = None
        self._workers = 0
        self._threads = 0
        self._error = f"connecting to the Dask scheduler at {address}"
        self._closed = threading.Event()
        self._connected = threading.Event()
        self._watcher = threading.Thread(target=self._watch, name="caldoe-dask", daemon=True)
        self._watcher.start()

    # -- the connection ----------------------------------------------------------------------

    def _watch(self) -> None:
        delay = _BACKOFF_S[0]
        while not self._closed.is_set():
            client = self._client
            if client is None:
                try:
                    client = self._connect()
                except Exception as exc:  # noqa: BLE001 - unreachable, refused, timed out
                    self._error = f"cannot reach the Dask scheduler at {self.address}: {exc}"
                    log.warning("%s; retrying in %.1f s", self._error, delay)
                    self._closed.wait(delay)
                    delay = min(2.0 * delay, _BACKOFF_S[1])
                    continue
                delay = _BACKOFF_S[0]
            self._observe(client)
            self._closed.wait(self._interval)

    def _connect(self) -> Any:
        from distributed import Client

        client = Client(self.address, timeout=self._connect_timeout_s, set_as_default=False)
        if self._closed.is_set():
            client.close()
            raise RuntimeError("the pool was closed")
        self._client = client
        log.info("connected to the Dask scheduler at %s", self.address)
        return client

    def _observe(self, client: Any) -> None:
        """Refresh the live worker and thread counts; drop a client that gave up."""
        status = getattr(client, "status", "closed")
        if status == "running":
            try:
                threads = client.nthreads()
            except Exception as exc:  # noqa: BLE001 - lost between the check and the call
                self._error = f"lost the Dask scheduler: {exc}"
                self._connected.clear()
                return
            self._workers, self._threads = len(threads), sum(threads.values())
            self._error = "" if threads else "the Dask cluster has no workers"
            self._connected.set()
            return
        self._connected.clear()
        self._error = f"lost the Dask scheduler at {self.address} (client {status})"
        if status in ("closed", "closing", "failed"):
            # distributed reconnects by itself for a while; once it has given up, start anew
            self._client = None
            with contextlib.suppress(Exception):
                client.close(timeout=2)

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    @property
    def slots(self) -> int:
        """Items that may run at once: the cluster's live threads (0 while disconnected)."""
        if not self.connected:
            return 0
        return self._fixed_slots or self._threads

    def state(self) -> dict[str, Any]:
        """What health reports: connected, workers, slots, and the last connection error."""
        return {
            "kind": "dask",
            "address": self.address,
            "connected": self.connected,
            "workers": self._workers if self.connected else 0,
            "slots": self.slots,
            "error": self._error,
        }

    def wait_connected(self, timeout_s: float) -> bool:
        return self._connected.wait(timeout_s)

    # -- items -------------------------------------------------------------------------------

    def run(
        self, slot: int, action: str, request_json: str, on_progress: ProgressFn | None = None
    ) -> tuple[bool, str]:
        """Run one item as a task (progress is not streamed back from a Dask worker).

        Raises :class:`ItemLost` when the scheduler is not connected or loses the task.
        """
        client = self._client
        if client is None or not self.connected:
            raise ItemLost(self._error or "the Dask scheduler is not connected")
        from distributed import Variable

        name = f"caldoe-started-{uuid.uuid4().hex}"
        try:
            fut = client.submit(
                _dask_task,
                self._target,
                name,
                action,
                request_json,
                self.time_limit_s,
                self.compiled,
                self.max_work,
                pure=False,
            )
            note = Variable(name, client=client)
        except Exception as exc:  # noqa: BLE001 - a client closed under us
            raise ItemLost(f"cannot submit to the Dask scheduler: {exc!r}") from exc
        try:
            return self._wait(client, fut, note)
        finally:
            with contextlib.suppress(Exception):
                note.delete()

    def _wait(self, client: Any, fut: Any, note: Any) -> tuple[bool, str]:
        from distributed import KilledWorker
        from distributed import TimeoutError as DaskTimeout

        started: float | None = None
        limit = self.time_limit_s + _GRACE_S
        while True:
            try:
                ok, payload = fut.result(timeout=0.5)
                return bool(ok), str(payload)
            except (DaskTimeout, TimeoutError):
                pass
            except KilledWorker as exc:
                return False, error_json(
                    "worker_crash", f"the item killed the Dask workers that ran it: {exc}"
                )
            except Exception as exc:  # noqa: BLE001 - cancelled with the scheduler, comm lost
                raise ItemLost(f"the Dask scheduler lost the item: {exc!r}") from exc
            if self._closed.is_set():
                with contextlib.suppress(Exception):
                    fut.cancel()
                return False, error_json("cancelled", "the pool was closed under this item")
            if client is not self._client or getattr(client, "status", "") != "running":
                raise ItemLost(self._error or "lost the Dask scheduler")
            now = time.monotonic()
            if started is None and self._started(note):
                started = now
            if started is not None and now - started > limit:
                with contextlib.suppress(Exception):  # the client may be closing: no matter
                    fut.cancel()
                return False, error_json(
                    "time_limit",
                    f"the item ran past its time limit of {self.time_limit_s:.0f} s on its "
                    "Dask worker",
                )

    @staticmethod
    def _started(note: Any) -> bool:
        """Whether the worker has noted the item's start."""
        try:
            note.get(timeout=0.05)
        except Exception:  # noqa: BLE001 - not yet (a time-out), or asked again next poll
            return False
        return True

    def close(self) -> None:
        self._closed.set()
        self._connected.clear()
        client, self._client = self._client, None
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=5)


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
