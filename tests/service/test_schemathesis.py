"""Fuzz the OpenAPI with schemathesis: no input may produce a server error (bounded)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

schemathesis = pytest.importorskip("schemathesis")

from service.app import create_app  # noqa: E402
from tests.service.conftest import make_settings  # noqa: E402

_APP = create_app(
    make_settings(Path(tempfile.mkdtemp(prefix="caldoe-fuzz-")), request_time_limit_s=1.0),
    dispatch=False,
)
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case) -> None:  # type: ignore[no-untyped-def]
    response = case.call()
    assert response.status_code < 500, (case.method, case.path, response.text[:500])
