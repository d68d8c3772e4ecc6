"""A request cannot write a line into the server's log that reads as the server's own:
control characters from a path (or any field logged) are escaped (issue 40)."""

from __future__ import annotations

import io
import logging
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from caldoe.service import logs
from caldoe.service.http.app import create_app
from tests.service.conftest import make_settings


@pytest.fixture()
def log_text() -> Iterator[io.StringIO]:
    """The caldoe loggers' lines, formatted as ``caldoe serve`` formats them."""
    out = io.StringIO()
    handler = logging.StreamHandler(out)
    handler.setFormatter(logs.SafeFormatter(logs._FORMAT, "%Y-%m-%d %H:%M:%S"))
    root = logging.getLogger("caldoe")
    old = root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    yield out
    root.removeHandler(handler)
    root.setLevel(old)


def test_a_forged_line_in_a_path_stays_on_the_requests_own_line(
    tmp_path: Path, log_text: io.StringIO
) -> None:
    app = create_app(make_settings(tmp_path), dispatch=False)
    forged = "x%0A2026-12-22%2003:50:00%20caldoe%20ERROR%20FORGED%1B%5B31m"
    with TestClient(app) as c:
        r = c.get(f"/v1/jobs/{forged}")
    assert r.status_code == 404
    lines = [line for line in log_text.getvalue().splitlines() if "FORGED" in line]
    assert len(lines) == 1, log_text.getvalue()
    (line,) = lines
    assert "caldoe.access INFO GET /v1/jobs/x\\n2026-12-22 03:50:00 caldoe ERROR FORGED" in line
    assert "\x1b" not in log_text.getvalue() and "\\x1b[31m" in line
    assert not any(
        ln.startswith("2026-12-22 03:50:00 caldoe ERROR") for ln in log_text.getvalue().splitlines()
    )


def test_serve_installs_the_escaping_formatter() -> None:
    root = logging.getLogger("caldoe")
    before = list(root.handlers)
    try:
        logs.configure()
        ours = [h for h in root.handlers if getattr(h, "_caldoe", False)]
        assert ours and all(isinstance(h.formatter, logs.SafeFormatter) for h in ours)
    finally:
        for h in [h for h in root.handlers if h not in before]:
            root.removeHandler(h)


def test_every_control_character_is_escaped_and_text_is_kept() -> None:
    text = "".join(chr(c) for c in range(0xA0)) + "µm ° ü"
    escaped = logs.escape_controls(text)
    assert all(ord(ch) >= 0xA0 or 0x20 <= ord(ch) < 0x7F for ch in escaped)
    assert escaped.endswith("µm ° ü") and "\\n" in escaped and "\\x1b" in escaped
