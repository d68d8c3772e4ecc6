"""API keys: every route but health needs one; a job belongs to its key."""

from __future__ import annotations

from fastapi.testclient import TestClient

from caldoe.service.http.app import create_app
from tests.service.conftest import make_settings

A = {"X-API-Key": "key-a"}
B = {"Authorization": "Bearer key-b"}


def test_isolation_between_keys(tmp_path) -> None:  # type: ignore[no-untyped-def]
    app = create_app(make_settings(tmp_path, api_keys=["key-a", "key-b"]), dispatch=False)
    with TestClient(app) as c:
        assert c.get("/v1/health").status_code == 200  # no key needed
        assert c.get("/v1/studies").status_code == 401
        assert c.get("/v1/studies", headers={"X-API-Key": "wrong"}).status_code == 401
        assert (
            c.post(
                "/v1/studies/precalibration/analyze", json={"study": "precalibration"}
            ).status_code
            == 401
        )
        assert c.get("/v1/studies", headers=A).status_code == 200
        job_b = c.post(
            "/v1/jobs", json={"requests": [{"study": "precalibration"}]}, headers=B
        ).json()["id"]
        # key A can neither read, list, stream nor cancel key B's job
        assert c.get(f"/v1/jobs/{job_b}", headers=A).status_code == 404
        assert c.get(f"/v1/jobs/{job_b}/results", headers=A).status_code == 404
        assert c.delete(f"/v1/jobs/{job_b}", headers=A).status_code == 404
        assert job_b not in [j["id"] for j in c.get("/v1/jobs", headers=A).json()["data"]]
        assert c.get("/v1/jobs", headers=A).json()["count"] == 0
        # B still sees it, uncancelled
        assert c.get(f"/v1/jobs/{job_b}", headers=B).json()["status"] == "queued"
        assert [j["id"] for j in c.get("/v1/jobs", headers=B).json()["data"]] == [job_b]
        # the same idempotency key under two owners makes two jobs
        h = {"Idempotency-Key": "k"}
        ja = c.post(
            "/v1/jobs", json={"requests": [{"study": "precalibration"}]}, headers=A | h
        ).json()["id"]
        jb = c.post(
            "/v1/jobs", json={"requests": [{"study": "precalibration"}]}, headers=B | h
        ).json()["id"]
        assert ja != jb
