"""A job store that refuses writes (a full disk) and then accepts them again: the items
whose results could not be stored are stored without a restart, and health says
``degraded`` with the reason meanwhile (issue 40)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from fastapi.testclient import TestClient

from caldoe.service.http.app import create_app
from caldoe.service.jobs.store import StoreError

from .conftest import make_settings, wait_done


def test_results_refused_by_a_full_store_are_stored_once_it_takes_writes(tmp_path: Path) -> None:
    app = create_app(make_settings(tmp_path, poll_interval_s=0.02))
    with TestClient(app) as c:
        disp = app.state.dispatcher
        store = disp.store
        full = threading.Event()
        real_finish, real_beat = store.finish, store.heartbeat

        def finish(**kw):  # type: ignore[no-untyped-def]
            if full.is_set():
                raise StoreError("database or disk is full")
            return real_finish(**kw)

        def heartbeat(*a, **kw):  # type: ignore[no-untyped-def]
            if full.is_set():
                raise StoreError("database or disk is full")
            return real_beat(*a, **kw)

        store.finish, store.heartbeat = finish, heartbeat
        full.set()
        job = c.post(
            "/v1/jobs",
            json={"requests": [{"study": "precalibration", "id": str(i)} for i in range(4)]},
        ).json()
        t_end = time.monotonic() + 120
        health = c.get("/v1/health").json()
        while health["status"] != "degraded" and time.monotonic() < t_end:
            time.sleep(0.1)
            health = c.get("/v1/health").json()
        assert health["status"] == "degraded", health
        assert "disk is full" in health["reason"]
        time.sleep(1.0)
        state = c.get(f"/v1/jobs/{job['id']}").json()
        assert state["progress"]["done"] == 0  # nothing could be stored
        full.clear()  # the space is freed: no restart
        done = wait_done(c, job["id"], timeout_s=120)
        assert done["status"] == "done" and done["progress"]["done"] == 4
        lines = c.get(f"/v1/jobs/{job['id']}/results").text.splitlines()
        assert len(lines) == 4
        t_end = time.monotonic() + 30
        while c.get("/v1/health").json()["status"] != "ok" and time.monotonic() < t_end:
            time.sleep(0.1)
        assert c.get("/v1/health").json()["status"] == "ok"
