"""A small text progress bar for job waits (standard error)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    def __init__(self, total: int, stream: TextIO | None = None, width: int = 30) -> None:
        self.total = max(total, 1)
        self.stream = stream or sys.stderr
        self.width = width
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -1.0
        self._t0 = time.monotonic()

    def update(self, done: int, failed: int = 0, *, final: bool = False) -> None:
        finished = done + failed
        now = time.monotonic()
        if not final and not self._tty and now - self._last < 2.0:
            return
        self._last = now
        filled = int(self.width * finished / self.total)
        bar = "#" * filled + "." * (self.width - filled)
        text = f"[{bar}] {finished}/{self.total} ({failed} failed) {now - self._t0:5.1f} s"
        end = "\n" if final or not self._tty else ""
        self.stream.write(("\r" if self._tty else "") + text + end)
        self.stream.flush()
