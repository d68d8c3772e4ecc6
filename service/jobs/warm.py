"""Warm the catalogue: build each designable study's default design NLP once, so that the
compiled libraries of the small ones land in the on-disk cache (``CALDOE_CACHE_DIR``).

``caldoe serve`` starts this in a low-priority child process at start-up (turn it off with
``CALDOE_WARM=false`` or ``caldoe serve --no-warm``): the solve workers serve the
interpreted NLP until a library is there, then switch to it.  Run by hand as
``python -m service.jobs.warm``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import sys
import time

log = logging.getLogger("caldoe.warm")


def warm_catalogue() -> list[tuple[str, str]]:
    """Optimize every Study-based study's default request once (one start, compiled where
    the NLP is small, waiting for each build); returns ``(study, outcome)`` pairs."""
    from caldoe.service import actions

    out = []
    for name in _designable():
        t0 = time.perf_counter()
        try:
            req = actions.parse(default_request(name))
            actions.optimize(req, None, compiled=True, compile_wait=True)
            out.append((name, f"ready in {time.perf_counter() - t0:.1f} s"))
        except actions.RequestError as exc:  # a default that needs more input: skip it
            out.append((name, f"skipped: {exc}"))
    return out


def default_request(name: str) -> dict[str, object]:
    """The default design request of a study: one start, and the chained studies'
    baseline from the default pre-calibration."""
    from caldoe.optim.studies import STUDIES

    body: dict[str, object] = {"study": name, "solver": {"starts": 1}}
    if STUDIES[name].inputs:
        body["precalibration"] = {"study": "precalibration"}
    return body


def _designable() -> list[str]:
    from caldoe.optim.studies import STUDIES
    from caldoe.schemas import REQUEST_MODELS

    return [name for name in STUDIES if name in REQUEST_MODELS]


def start_in_background() -> subprocess.Popen[bytes] | None:
    """``python -m service.jobs.warm`` as a child at the lowest CPU priority (None on failure)."""
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "caldoe.service.jobs.warm"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=lambda: os.nice(19),  # noqa: PLW1509 - no threads yet in the child
        )
    except OSError as exc:
        log.warning("cannot start warming the catalogue: %s", exc)
        return None


def stop(proc: subprocess.Popen[bytes] | None) -> None:
    if proc is not None and proc.poll() is None:
        proc.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(5)


def main() -> int:
    """Warm once per machine at a time: a second caller (another HTTP process) leaves."""
    import fcntl

    from caldoe.service.jobs.orphan import watch_parent

    watch_parent()  # a warm-up whose service was killed stops

    from caldoe.optim.design.compiled import cache_dir

    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".warm.lock", "a+") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return 0
        for study, outcome in warm_catalogue():
            print(f"{study}: {outcome}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
