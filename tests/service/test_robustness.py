"""Inputs that once gave a 500, auth corner cases, and a store with a lifetime."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.service.http.app import create_app
from caldoe.service.jobs.store import IdempotencyConflict, ItemIn, JobStore, QuotaExceeded
from tests.service.conftest import example, make_settings

KEY = {"X-API-Key": "key-a"}
NOT_PSD = [[0.01, 0.0, 0.0], [0.0, 1e-5, 0.0], [0.0, 0.0, -1e-5]]
ASYMMETRIC = [[0.01, 0.002, 0.0], [0.0, 1e-5, 0.0], [0.0, 0.0, 1e-5]]


@pytest.fixture(scope="module")
def keyed(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    app = create_app(
        make_settings(tmp_path_factory.mktemp("keyed"), api_keys=["key-a"], max_body_bytes=2000),
        dispatch=False,
    )
    return TestClient(app, raise_server_exceptions=False)


@pytest.mark.parametrize(
    "study", ["point", "joint_orientation", "joint_angle", "joint_stiffness", "link_parameters"]
)
@pytest.mark.parametrize("action", ["analyze", "optimize"])
@pytest.mark.parametrize("covariance", [NOT_PSD, ASYMMETRIC])
def test_a_bad_baseline_covariance_is_a_422_naming_it(
    client: TestClient, study: str, action: str, covariance: list[list[float]]
) -> None:
    body = {"study": study, "baseline": {"L": 1610, "covariance": covariance}}
    r = client.post(f"/v1/studies/{study}/{action}", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["loc"] == ["baseline", "covariance"]


def test_an_untriangulable_measured_point_is_a_422_naming_it(client: TestClient) -> None:
    body = example("identification.json")
    body["measured"][6] = [1597.879, 0, -767.445]
    r = client.post("/v1/studies/identification/analyze", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["loc"] == ["measured", "6"]


def test_a_vanishing_theodolite_resolution_is_a_422_naming_it(client: TestClient) -> None:
    body = example("pose_design.json")
    body["theodolites"]["instrument"]["elevation_resolution_arcsec"] = 1.5e-92
    r = client.post("/v1/studies/pose_design/analyze", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["loc"] == [
        "theodolites",
        "instrument",
        "elevation_resolution_arcsec",
    ]


def test_a_huge_offset_is_a_422(client: TestClient) -> None:
    r = client.get("/v1/jobs", params={"offset": 9223372036854775808})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["query", "offset"]


@pytest.mark.parametrize(
    "headers",
    [
        {"X-API-Key": "clé".encode()},
        {"Authorization": "Bearer ключ".encode()},
        {"X-API-Key": b"\xff\xfe"},
    ],
)
def test_a_non_ascii_key_is_a_401(keyed: TestClient, headers: dict[str, bytes]) -> None:
    for path in ("/v1/studies", "/v1/jobs"):
        assert keyed.get(path, headers=headers).status_code == 401  # type: ignore[arg-type]


def test_an_empty_x_api_key_does_not_hide_a_bearer_token(keyed: TestClient) -> None:
    r = keyed.get("/v1/jobs", headers={"X-API-Key": "", "Authorization": "Bearer key-a"})
    assert r.status_code == 200


def test_the_key_is_checked_before_the_body(keyed: TestClient) -> None:
    r = keyed.post("/v1/studies/precalibration/analyze", json={"study": "precalibration", "x": 1})
    assert r.status_code == 401
    r = keyed.post("/v1/jobs", json={"requests": "nonsense"})
    assert r.status_code == 401
    r = keyed.post(
        "/v1/studies/precalibration/analyze",
        json={"study": "precalibration", "x": 1},
        headers=KEY,
    )
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["x"]


def test_docs_follow_docs_public_when_keys_are_set(tmp_path: Path, keyed: TestClient) -> None:
    for path in ("/openapi.json", "/docs", "/redoc"):
        assert keyed.get(path).status_code == 401
        assert keyed.get(path, headers=KEY).status_code == 200
    public = TestClient(
        create_app(make_settings(tmp_path, api_keys=["key-a"], docs_public=True), dispatch=False)
    )
    for path in ("/openapi.json", "/docs", "/redoc"):
        assert public.get(path).status_code == 200


def test_a_chunked_body_over_the_limit_is_413(keyed: TestClient) -> None:
    def chunks() -> Any:
        for _ in range(10):
            yield b" " * 500

    r = keyed.post("/v1/studies/precalibration/analyze", content=chunks(), headers=KEY)
    assert r.status_code == 413 and "CALDOE_MAX_BODY_BYTES" in r.json()["detail"]

    def small() -> Any:
        yield b'{"study": '
        yield b'"precalibration"}'

    r = keyed.post(
        "/v1/studies/precalibration/analyze",
        content=small(),
        headers={**KEY, "content-type": "application/json"},
    )
    assert r.status_code == 200


def test_an_unexpected_error_is_a_json_500_with_an_id_and_no_server_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from caldoe.service.http.routes import pooled

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError(f"boom in {__file__}")

    # the HTTP process's own part of a request (the work itself runs in a worker)
    monkeypatch.setattr(pooled, "worker_answer", broken)
    # raise_server_exceptions: the error must end in the app, not reach the server (which
    # would then drop the connection)
    c = TestClient(create_app(make_settings(tmp_path), dispatch=False))
    r = c.post("/v1/studies/precalibration/analyze", json={"study": "precalibration"})
    assert r.status_code == 500
    body = r.json()
    assert len(body["error_id"]) == 12 and body["error_id"] in body["detail"]
    assert "boom" not in r.text and os.sep + "tests" not in r.text
    assert body["error_id"] in caplog.text and "boom" in caplog.text  # the log has it
    assert c.get("/v1/health").status_code == 200


def test_a_batch_items_internal_error_carries_no_traceback() -> None:
    from caldoe.service.jobs.worker import run_item

    ok, payload = run_item("analyze", json.dumps({"study": "precalibration"}), None)
    assert ok
    ok, payload = run_item("analyze", "[1, 2", None)  # not JSON at all: a bug-shaped failure
    err = json.loads(payload)
    assert not ok and err["type"] == "internal_error"
    assert set(err) == {"type", "message", "error_id"} and ".py" not in payload


# -- the store -------------------------------------------------------------------------------


def _items(n: int = 2, tag: str = "x") -> list[ItemIn]:
    return [
        ItemIn(client_id=f"{tag}{i}", action="analyze", request={"study": "precalibration"})
        for i in range(n)
    ]


def test_an_idempotency_key_reused_for_another_batch_is_refused(
    client: TestClient, tmp_path: Path
) -> None:
    h = {"Idempotency-Key": "same-key-for-two-bodies"}
    first = client.post("/v1/jobs", json={"requests": [{"study": "precalibration"}]}, headers=h)
    again = client.post("/v1/jobs", json={"requests": [{"study": "precalibration"}]}, headers=h)
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    other = client.post(
        "/v1/jobs", json={"requests": [{"study": "precalibration", "id": "z"}]}, headers=h
    )
    assert other.status_code == 422
    assert other.json()["errors"][0]["loc"] == ["header", "Idempotency-Key"]
    store = JobStore(tmp_path / "s.sqlite")
    store.create_job(owner="o", items=_items(), idempotency_key="k")
    with pytest.raises(IdempotencyConflict):
        store.create_job(owner="o", items=_items(tag="y"), idempotency_key="k")


def test_quotas_cap_jobs_in_flight_and_stored_bytes(tmp_path: Path) -> None:
    store = JobStore(tmp_path / "s.sqlite")
    store.create_job(owner="o", items=_items(), max_in_flight=2)
    store.create_job(owner="o", items=_items(), max_in_flight=2)
    with pytest.raises(QuotaExceeded) as e:
        store.create_job(owner="o", items=_items(), max_in_flight=2)
    assert e.value.kind == "jobs"
    store.create_job(owner="other", items=_items(), max_in_flight=2)  # per owner
    with pytest.raises(QuotaExceeded) as e:
        store.create_job(owner="o", items=_items(50), max_bytes=1000)
    assert e.value.kind == "bytes"
    app = create_app(make_settings(tmp_path / "svc", max_jobs_in_flight=1), dispatch=False)
    with TestClient(app) as c:
        body = {"requests": [{"study": "precalibration"}]}
        assert c.post("/v1/jobs", json=body).status_code == 202
        r = c.post("/v1/jobs", json=body)
        assert r.status_code == 429 and "CALDOE_MAX_JOBS_IN_FLIGHT" in r.json()["detail"]


def test_purge_deletes_finished_jobs_past_the_retention_and_shrinks_the_file(
    tmp_path: Path,
) -> None:
    store = JobStore(tmp_path / "s.sqlite")
    big = {"study": "precalibration", "note": "x" * 20_000}
    old, _ = store.create_job(
        owner="o", items=[ItemIn(client_id=None, action="analyze", request=big)] * 200
    )
    running, _ = store.create_job(owner="o", items=_items(1))
    for item in store.claim(201):
        if item.job_id == old:
            store.finish(job_id=old, idx=item.idx, ok=True, payload='{"study": "x"}')
    size_before = store.path.stat().st_size
    assert store.purge(older_than_s=3600) == 0  # finished, but not old enough
    assert store.purge(older_than_s=3600, now=time.time() + 7200) == 1
    assert store.get_job(owner="o", job_id=old) is None
    assert store.get_job(owner="o", job_id=running) is not None  # unfinished: kept
    with store._connect() as db:
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    assert store.path.stat().st_size < size_before / 4


def test_delete_with_purge_removes_the_job(client: TestClient) -> None:
    job = client.post("/v1/jobs", json={"requests": [{"study": "precalibration"}]}).json()
    r = client.delete(f"/v1/jobs/{job['id']}", params={"purge": True})
    assert r.status_code == 200
    assert client.get(f"/v1/jobs/{job['id']}").status_code == 404
    assert client.delete(f"/v1/jobs/{job['id']}", params={"purge": True}).status_code == 404
