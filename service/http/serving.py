"""Running the HTTP service under uvicorn so that it starts on a busy machine, says when it
is ready, and gives up (with the reason, exit status 3) instead of restarting forever.

One HTTP process is the default (``CALDOE_HTTP_WORKERS``): the heavy work runs in worker
processes anyway, and a single process has no start-up health check to miss.  Measured on
this kind of machine (2 cores) with four busy loops holding both cores: one process
answered ``/v1/health`` in 14 s; two processes with uvicorn's default 5 s health check
never did (each HTTP worker was killed while still importing the engine, about 5 s of
CPU, and a new one started, for as long as anyone waited).

With several HTTP processes (``--http-workers N``) the supervisor here gives each one
:data:`START_S` to come up, checks them with :data:`HEALTHCHECK_S`, and stops the whole
service after :data:`MAX_RESTARTS` deaths within :data:`RESTART_WINDOW_S`: a worker that
cannot start would fail the same way every time.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from typing import Any

import uvicorn
from uvicorn.supervisors import Multiprocess

from caldoe.service.http import stopping

log = logging.getLogger("caldoe")

#: How long one HTTP worker process may take from its start to serving (it imports the
#: engine: about 5 s of CPU, so a minute or more of wall time on a loaded machine).
START_S = 300.0
#: How long a serving HTTP worker may take to answer the supervisor's ping.
HEALTHCHECK_S = 60
#: HTTP worker deaths within :data:`RESTART_WINDOW_S` after which the service stops.
MAX_RESTARTS = 5
RESTART_WINDOW_S = 600.0
#: Exit status of a service that could not start or keep its workers (uvicorn's own).
START_FAILED = 3


def _ready_line(config: uvicorn.Config, processes: int) -> str:
    what = "1 HTTP process" if processes == 1 else f"{processes} HTTP processes"
    return f"ready: http://{config.host}:{config.port} ({what}, pid {os.getpid()})"


class _Server(uvicorn.Server):
    """uvicorn's server, logging one line once it listens (uvicorn's own start-up lines
    are below the service's log level), and telling the app's pools of a stop before it
    drains its connections (:mod:`.stopping`)."""

    async def startup(self, sockets: Any = None) -> None:
        await super().startup(sockets=sockets)
        if self.started:
            log.info("%s", _ready_line(self.config, 1))

    def handle_exit(self, sig: int, frame: Any) -> None:
        stopping.begin(float(self.config.timeout_graceful_shutdown or STOP_GRACE_S))
        super().handle_exit(sig, frame)


class _Supervisor(Multiprocess):
    """uvicorn's multi-process supervisor with a start-up deadline and a restart budget."""

    def __init__(self, config: uvicorn.Config, sockets: list[Any]) -> None:
        super().__init__(config, sockets)
        self.failed: str | None = None
        self._deaths: list[float] = []

    def init_processes(self) -> None:
        super().init_processes()
        deadline = time.monotonic() + START_S
        pending = list(self.processes)
        while pending and not self.should_exit.is_set():
            self.handle_signals()  # Ctrl-C while the workers import is honoured
            for process in list(pending):
                if not process.process.is_alive():
                    self._fail(
                        f"an HTTP worker process exited while starting (exit code "
                        f"{process.exitcode}); its error is above"
                    )
                    return
                if process.is_ready(timeout=0.5):
                    pending.remove(process)
            if pending and time.monotonic() > deadline:
                self._fail(f"an HTTP worker process was not serving after {START_S:.0f} s")
                return
        if not self.should_exit.is_set():
            log.info("%s", _ready_line(self.config, len(self.processes)))

    def keep_subprocess_alive(self) -> None:
        if self.should_exit.is_set():
            return
        for idx, process in enumerate(self.processes):
            if process.is_alive(timeout=self.config.timeout_worker_healthcheck):
                continue
            process.kill()
            process.join()
            if self.should_exit.is_set():
                return
            now = time.monotonic()
            self._deaths = [t for t in self._deaths if now - t < RESTART_WINDOW_S] + [now]
            reason = f"exit code {process.exitcode}" if process.exitcode else "did not answer"
            if len(self._deaths) > MAX_RESTARTS:
                self._fail(
                    f"HTTP worker processes died {len(self._deaths)} times within "
                    f"{RESTART_WINDOW_S:.0f} s (the last: {reason})"
                )
                return
            log.warning("an HTTP worker process died (%s): starting another", reason)
            replacement = type(process)(self.config, self.sockets)
            replacement.start()
            self.processes[idx] = replacement

    def _fail(self, reason: str) -> None:
        self.failed = reason
        log.error("cannot serve: %s; stopping", reason)
        self.should_exit.set()


#: Seconds from a SIGTERM to the server's exit (``CALDOE_STOP_GRACE_S``).
STOP_GRACE_S = 10.0


def run(
    app: Any, *, host: str, port: int, http_workers: int, stop_grace_s: float = STOP_GRACE_S
) -> int:
    """Serve ``app`` (an app object for one process; for several, an import string of a
    factory) until a signal; the exit status: 0 after a clean stop, :data:`START_FAILED`
    when the service could not start or keep its HTTP workers."""
    config = uvicorn.Config(
        app,
        factory=isinstance(app, str),
        host=host,
        port=port,
        workers=http_workers,
        log_level="warning",
        access_log=False,
        timeout_worker_healthcheck=HEALTHCHECK_S,
        # the requests still open when the grace is over are closed: the server exits
        timeout_graceful_shutdown=max(int(round(stop_grace_s)), 1),
    )
    try:  # bound before anything starts: a port in use ends here, with uvicorn's reason
        sock = config.bind_socket()
    except SystemExit:
        log.error("cannot serve: cannot bind %s:%d (the reason is above)", host, port)
        return START_FAILED
    if http_workers == 1:
        server = _Server(config)
        # SystemExit: uvicorn's exit on a failed start; KeyboardInterrupt: the Ctrl-C that
        # uvicorn re-raises once it has shut down cleanly (as uvicorn.run swallows it)
        with contextlib.suppress(SystemExit, KeyboardInterrupt):
            server.run(sockets=[sock])
        if not server.started:
            log.error("cannot serve: the start failed (the reason is above)")
            return START_FAILED
        return 0
    supervisor = _Supervisor(config, sockets=[sock])
    supervisor.run()
    return START_FAILED if supervisor.failed else 0
