"""Contract tests of every route (FastAPI's TestClient, a real local pool behind it)."""

from __future__ import annotations

import json
import time

import pytest
from fastapi.testclient import TestClient

from caldoe.schemas.responses import Health
from tests.service.conftest import example, make_settings, results_of, wait_done, wait_workers


def test_health(client: TestClient) -> None:
    body = client.get("/v1/health").json()
    assert body["status"] == "ok" and body["auth"] is False and body["executor"] == "local"
    # documented by a response model, so a generated client can read it
    ok = client.get("/openapi.json").json()["paths"]["/v1/health"]["get"]["responses"]["200"]
    assert ok["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/Health"}
    Health.model_validate(body)


def test_catalogue_lists_every_study_with_units_bounds_and_schema(client: TestClient) -> None:
    body = client.get("/v1/studies").json()
    assert body["count"] == len(body["data"]) >= 2
    pre = {s["name"]: s for s in body["data"]}["precalibration"]
    setup = {v["name"]: v for v in pre["setup"]}
    assert setup["L"]["unit"] == "mm" and setup["L"]["bounds"] == [500.0, 3000.0]
    assert [e["name"] for e in pre["estimates"]] == ["L", "gamma1", "gamma2"]
    assert pre["request_schema"]["properties"]["study"]["const"] == "precalibration"


def test_analyze_returns_the_foundation_contract(client: TestClient) -> None:
    r = client.post("/v1/studies/precalibration/analyze", json=example("precalibration.json"))
    assert r.status_code == 200
    body = r.json()
    assert set(body["estimates"]) == {"L", "gamma1", "gamma2"}
    assert body["estimates"]["L"]["unit"] == "mm"
    assert body["covariance"]["names"] == ["L", "gamma1", "gamma2"]
    r = client.post("/v1/studies/point/analyze", json=example("point.json"))
    assert r.status_code == 200 and len(r.json()["ellipsoid"]["radii"]) == 3


def test_optimize_returns_status_and_report(client: TestClient) -> None:
    r = client.post("/v1/studies/precalibration/optimize", json=example("precalibration.json"))
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "optimal" == body["solver"]["status"]
    assert body["objective_value"] < body["initial_objective_value"]


def test_optimize_time_limit_is_an_answer(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from caldoe.service.http.app import create_app

    app = create_app(make_settings(tmp_path, request_time_limit_s=1e-6), dispatch=False)
    with TestClient(app) as c:
        wait_workers(c)  # the limit counts a worker's start: no answer could come before
        r = c.post("/v1/studies/precalibration/optimize", json={"study": "precalibration"})
    assert r.status_code == 200
    assert r.json()["status"] == "time_limit"


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("precalibration/optimize", {"study": "precalibration"}),
        ("precalibration/analyze", {"study": "precalibration", "monte_carlo": {"samples": 100}}),
        ("positioning_accuracy/analyze", example("positioning_accuracy.json")),
        ("pose_design/analyze", example("pose_design.json")),
        ("dynamics/analyze", example("dynamics.json")),
        ("joint_correction/analyze", example("joint_correction.json")),
    ],
)
def test_every_heavy_action_shares_the_concurrency_limit(
    client: TestClient, path: str, body: dict
) -> None:  # type: ignore[type-arg]
    pool = client.app.state.solve_pool  # type: ignore[attr-defined]
    taken = []
    while (slot := pool.try_acquire()) is not None:
        taken.append(slot)
    try:
        r = client.post(f"/v1/studies/{path}", json=body)
        assert r.status_code == 429 and "retry" in r.json()["detail"]
        assert r.headers["retry-after"] == "1"
    finally:
        for slot in taken:
            pool.release(slot)


BAD = [
    (b'{"study": "precalibration", "setup": {"L": NaN}}', ["setup", "L"], "finite"),
    (b'{"study": "precalibration", "setup": {"r1": 2000}}', ["setup", "r1"], "smaller than R"),
    (b'{"study": "precalibration", "colour": 1}', ["colour"], "is not a field here"),
    (
        b'{"study": "precalibration", "instrument": {"azimuth_resolution_arcsec": -1}}',
        ["instrument", "azimuth_resolution_arcsec"],
        "must be >= 0, got -1",
    ),
    (b'{"study": "precalibration", "setup": {"L": "far"}}', ["setup", "L"], "number"),
    (b'{"study": ', ["body"], "malformed JSON"),
    (b"[1, 2]", ["body"], "JSON object"),
]


def test_bad_input_is_422_with_field_paths(client: TestClient) -> None:
    for body, loc, words in BAD:
        for action in ("analyze", "optimize"):
            r = client.post(
                f"/v1/studies/precalibration/{action}",
                content=body,
                headers={"content-type": "application/json"},
            )
            assert r.status_code == 422, body
            detail = r.json()["errors"]
            assert any(d["loc"] == loc and words in d["msg"] for d in detail), (body, detail)


def test_unknown_study_and_route_are_404(client: TestClient) -> None:
    r = client.post("/v1/studies/triangle/analyze", json={})
    assert r.status_code == 404 and "unknown study" in r.json()["detail"]
    r = client.post("/v1/studies/precalibration/guess", json={})
    assert r.status_code == 404 and "unknown action" in r.json()["detail"]
    assert client.get("/v1/nowhere").status_code == 404


def test_body_size_limit(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from caldoe.service.http.app import create_app

    app = create_app(
        make_settings(tmp_path, max_body_bytes=1000, max_batch_items=2), dispatch=False
    )
    with TestClient(app) as c:
        big = {"study": "precalibration", "setup": {}, "pad": "x" * 2000}
        r = c.post("/v1/studies/precalibration/analyze", json=big)
        assert r.status_code == 413 and "CALDOE_MAX_BODY_BYTES" in r.json()["detail"]
        r = c.post("/v1/jobs", json={"requests": [{"study": "precalibration"}] * 3})
        assert r.status_code == 413 and "CALDOE_MAX_BATCH_ITEMS" in r.json()["detail"]


def test_jobs_lifecycle(client: TestClient) -> None:
    items = [
        {"id": "a", "study": "precalibration"},
        {"id": "b", "study": "precalibration", "action": "optimize", "solver": {"starts": 2}},
        {"id": "c", "study": "precalibration", "setup": {"r1": 5000}},  # fails when run
    ]
    r = client.post("/v1/jobs", json={"requests": items})
    assert r.status_code == 202
    job = r.json()
    assert job["status"] in ("queued", "running") and job["progress"]["total"] == 3
    done = wait_done(client, job["id"])
    assert done["status"] == "done"
    assert done["progress"] == {"done": 2, "failed": 1, "total": 3}
    assert "results" not in done  # the status stays small: results are paged separately
    by_id = {x["id"]: x for x in results_of(client, job["id"])}
    assert by_id["a"]["status"] == "done" and by_id["a"]["result"]["study"] == "precalibration"
    assert by_id["b"]["action"] == "optimize" and by_id["b"]["result"]["status"] == "optimal"
    assert by_id["c"]["status"] == "failed"
    assert "setup.r1" in by_id["c"]["error"]["message"]
    r = client.get(f"/v1/jobs/{job['id']}/results")
    assert r.headers["content-type"].startswith("application/x-ndjson")
    lines = [json.loads(x) for x in r.text.splitlines()]
    assert [x["index"] for x in lines] == [0, 1, 2]
    pages, after = [], -1
    while True:  # the cursor walks the same lines two at a time
        page = client.get(f"/v1/jobs/{job['id']}/results", params={"after": after, "limit": 2})
        pages += [json.loads(x) for x in page.text.splitlines()]
        if "x-next-cursor" not in page.headers:
            break
        after = int(page.headers["x-next-cursor"])
    assert pages == lines
    listed = client.get("/v1/jobs").json()
    assert job["id"] in [j["id"] for j in listed["data"]] and listed["count"] >= 1


def test_job_validation_names_the_item(client: TestClient) -> None:
    r = client.post(
        "/v1/jobs",
        json={
            "requests": [
                {"study": "precalibration"},
                {"study": "precalibration", "setup": {"L": "x"}},
            ]
        },
    )
    assert r.status_code == 422
    assert r.json()["errors"][0]["loc"][:2] == ["requests", 1]
    assert client.post("/v1/jobs", json={"requests": []}).status_code == 422
    assert (
        client.post(
            "/v1/jobs", json={"requests": [{"study": "precalibration", "action": "dance"}]}
        ).status_code
        == 422
    )


def test_idempotency_key_returns_the_same_job(client: TestClient) -> None:
    body = {"requests": [{"study": "precalibration"}]}
    h = {"Idempotency-Key": "retry-me"}
    a = client.post("/v1/jobs", json=body, headers=h).json()
    b = client.post("/v1/jobs", json=body, headers=h).json()
    c = client.post("/v1/jobs", json=body).json()
    assert a["id"] == b["id"] != c["id"]


def test_cancel(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from caldoe.service.http.app import create_app

    app = create_app(make_settings(tmp_path), dispatch=False)  # nothing runs: stays queued
    with TestClient(app) as c:
        job = c.post("/v1/jobs", json={"requests": [{"study": "precalibration"}] * 3}).json()
        assert job["status"] == "queued"
        r = c.delete(f"/v1/jobs/{job['id']}")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        assert c.get(f"/v1/jobs/{job['id']}").json()["status"] == "cancelled"
        assert c.delete("/v1/jobs/nope").status_code == 404
        assert c.get("/v1/jobs/nope").status_code == 404
        assert c.get("/v1/jobs/nope/results").status_code == 404


def test_openapi_and_docs(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    paths = set(spec["paths"])
    assert {
        "/v1/health",
        "/v1/studies",
        "/v1/studies/precalibration/analyze",
        "/v1/studies/point/optimize",
        "/v1/jobs",
        "/v1/jobs/{job_id}",
        "/v1/jobs/{job_id}/results",
    } <= paths
    assert client.get("/docs").status_code == 200


def test_analysis_only_study_is_served_from_the_catalogue(client: TestClient) -> None:
    cat = {s["name"]: s for s in client.get("/v1/studies").json()["data"]}
    assert cat["positioning_accuracy"]["actions"] == ["analyze"]
    assert cat["precalibration"]["actions"] == ["analyze", "optimize", "sweep"]
    r = client.post(
        "/v1/studies/positioning_accuracy/analyze", json=example("positioning_accuracy.json")
    )
    assert r.status_code == 200
    body = r.json()
    assert len(body["ellipsoid"]["radii"]) == 2 and body["monte_carlo"]["samples"] == 20000
    r = client.post("/v1/studies/positioning_accuracy/optimize", json={})
    assert r.status_code == 404 and "only analyzes" in r.json()["detail"]
    r = client.post(
        "/v1/studies/positioning_accuracy/analyze",
        json={
            "study": "positioning_accuracy",
            "robot": "planar_2r",
            "joints": [0],
            "joint_std": [1, 1],
        },
    )
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["joints"]
    job = client.post(
        "/v1/jobs",
        json={
            "requests": [
                {"id": "acc", **example("positioning_accuracy.json")},
                {"id": "opt", "action": "optimize", **example("positioning_accuracy.json")},
            ]
        },
    ).json()
    wait_done(client, job["id"])
    by_id = {x["id"]: x for x in results_of(client, job["id"])}
    assert by_id["acc"]["status"] == "done"
    assert (
        by_id["opt"]["status"] == "failed" and "only analyzes" in by_id["opt"]["error"]["message"]
    )


def test_misalignment_is_served(client: TestClient) -> None:
    r = client.post("/v1/studies/misalignment/analyze", json=example("misalignment.json"))
    assert r.status_code == 200
    body = r.json()
    assert body["shares"][0]["parameter"] == "theta2"
    assert body["workspace_maximum"]["status"] == "optimal"
    bad = {**example("misalignment.json"), "misalignments": {"zeta1": 1.0}}
    r = client.post("/v1/studies/misalignment/analyze", json=bad)
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["misalignments", "zeta1"]


def test_inverse_kinematics_is_served(client: TestClient) -> None:
    r = client.post(
        "/v1/studies/inverse_kinematics/analyze", json=example("inverse_kinematics.json")
    )
    assert r.status_code == 200
    body = r.json()
    # READY stretches the arm: with a1 1 mm short the real robot cannot reach it (its
    # closest approach, 3.6 mm, is the same from several starts): no joints, a status
    assert [s["status"] for s in body["solutions"]] == ["unreachable", "solved", "solved"]
    assert body["solutions"][0]["joints"] is None
    assert body["solutions"][0]["position_error_mm"] > 1.0
    bad = {**example("inverse_kinematics.json"), "targets": [{"position": [1, 2, 3]}]}
    r = client.post("/v1/studies/inverse_kinematics/analyze", json=bad)
    assert r.status_code == 422 and "not both" in r.json()["errors"][0]["msg"]
    bad = {
        "study": "inverse_kinematics",
        "robot": "puma560_thesis",
        "targets": [{"position": [500, 100, 300]}],
    }
    r = client.post("/v1/studies/inverse_kinematics/analyze", json=bad)
    assert r.status_code == 422
    assert r.json()["errors"][0]["loc"] == ["targets", "0", "rotation"]


def test_chapter_6_studies_are_served(client: TestClient) -> None:
    body = {**example("pose_design.json"), "candidates": {"count": 200}, "refine": False}
    r = client.post("/v1/studies/pose_design/analyze", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["status"] == "optimal" and len(r.json()["poses"]) == 12
    r = client.post("/v1/studies/identification/analyze", json=example("identification.json"))
    assert r.status_code == 200 and r.json()["status"] == "identified"
    bad = {**example("identification.json"), "measured": [[0, 0, 0]]}
    r = client.post("/v1/studies/identification/analyze", json=bad)
    assert r.status_code == 422 and "one measured point per pose" in r.text


def test_joint_orientation_is_served_with_its_structure_options(client: TestClient) -> None:
    body = {**example("joint_orientation.json"), "positions": 3}
    r = client.post("/v1/studies/joint_orientation/analyze", json=body)
    assert r.status_code == 200, r.text
    names = [o["name"] for o in r.json()["observations"]]
    assert names[-1] == "joint_P3" and len(names) == 12 + 8  # 3 positions + pre-calibration
    r = client.post(
        "/v1/studies/joint_orientation/optimize", json={**body, "solver": {"starts": 2}}
    )
    assert r.status_code == 200 and r.json()["status"] == "optimal"
    free = {k for k, v in r.json()["setup"].items() if v != body["setup"].get(k, v)}
    assert "theta_x" not in free and "phi_4" not in free


def test_link_parameters_is_served(client: TestClient) -> None:
    r = client.post("/v1/studies/link_parameters/analyze", json=example("link_parameters.json"))
    assert r.status_code == 200, r.text
    est = r.json()["estimates"]
    assert est["a1"]["value"] == pytest.approx(431.0, abs=0.05)
    assert est["d1"]["value"] == pytest.approx(154.5, abs=0.05)
    bad = {**example("link_parameters.json"), "misalignments": {"q9": 1.0}}
    r = client.post("/v1/studies/link_parameters/analyze", json=bad)
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["misalignments", "q9"]


def test_a_running_optimize_item_reports_its_starts(client: TestClient) -> None:
    item = {
        "id": "long",
        "study": "precalibration",
        "action": "optimize",
        "solver": {"starts": 200, "agree": 0},
    }
    job = client.post("/v1/jobs", json={"requests": [item]}).json()
    seen = []
    for _ in range(600):  # bounded: at most about a minute
        body = client.get(f"/v1/jobs/{job['id']}").json()
        seen += body["running"]
        if body["status"] == "done":
            break
        time.sleep(0.1)
    assert seen, "no progress was reported while the item ran"
    assert all(p["id"] == "long" and p["starts"] == 200 for p in seen)
    starts = [p["start"] for p in seen]
    # start 0: the solver is built and the starts begin (the page says so)
    assert starts == sorted(starts) and 0 <= starts[0] < 200 and starts[-1] >= 1
    assert body["status"] == "done" and body["running"] == []


@pytest.mark.parametrize(
    ("link", "loc", "words"),
    [
        ({"a": 300.0}, "convention", "is required"),
        ({"convention": "modified", "a": 300.0}, "convention", "'craig'"),
        ({"convention": "dh", "a": 300.0, "gamma": 0.5}, "gamma", "only a 'skew' link"),
    ],
)
def test_a_link_must_name_its_convention_and_only_a_skew_link_has_a_skew(
    client: TestClient,
    link: dict,
    loc: str,
    words: str,  # type: ignore[type-arg]
) -> None:
    body = {
        "study": "positioning_accuracy",
        "robot": {"links": [link]},
        "joints": [0],
        "joint_std": [1],
    }
    r = client.post("/v1/studies/positioning_accuracy/analyze", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["errors"]
    assert any(d["loc"][-1] == loc and "links" in d["loc"] and words in d["msg"] for d in detail), (
        detail
    )


def test_type_a_degrees_of_freedom_reach_the_answer(client: TestClient) -> None:
    body = {"study": "precalibration", "instrument": {"degrees_of_freedom": {"azimuth": 4}}}
    r = client.post("/v1/studies/precalibration/analyze", json=body)
    assert r.status_code == 200, r.text
    for est in r.json()["estimates"].values():
        assert est["degrees_of_freedom"] >= 4 and est["coverage_factor"] > 1.96
    plain = client.post("/v1/studies/precalibration/analyze", json={"study": "precalibration"})
    assert all(e["degrees_of_freedom"] is None for e in plain.json()["estimates"].values())
    bad = {"study": "precalibration", "instrument": {"degrees_of_freedom": {"colour": 4}}}
    r = client.post("/v1/studies/precalibration/analyze", json=bad)
    assert r.status_code == 422
    assert any("degrees_of_freedom" in d["loc"] for d in r.json()["errors"])


def test_an_item_cancelled_by_a_closing_pool_is_a_503_to_retry() -> None:
    """The solve pool closed under a running item (the service stopping) is not a fault of
    the service's code: 503 with Retry-After, never a 500 (the fuzz once met it)."""
    from caldoe.service.http.routes.pooled import worker_answer
    from caldoe.service.jobs.worker import error_json

    r = worker_answer(False, error_json("cancelled", "the pool was closed under this item"))
    assert r.status_code == 503 and r.headers["retry-after"] == "1"
    assert json.loads(r.body)["detail"] == "the pool was closed under this item"


def test_link_compliance_is_served(client: TestClient) -> None:
    body = example("link_compliance.json")
    r = client.post("/v1/studies/link_compliance/analyze", json=body)
    assert r.status_code == 200, r.text
    est = r.json()["estimates"]
    assert est["EI"]["value"] == pytest.approx(202867.0, rel=1e-9)
    assert est["EI"]["unit"] == "N*m^2"
    names = [o["name"] for o in r.json()["observations"]]
    assert names[:6] == ["Y_1_1", "Y_2_1", "Y_3_1", "Y_1_2", "Y_2_2", "Y_3_2"]
    r = client.post(
        "/v1/studies/link_compliance/optimize",
        json={**body, "monte_carlo": None, "solver": {"starts": 4}},
    )
    assert r.status_code == 200 and r.json()["status"] == "optimal", r.text
    assert r.json()["estimates"]["EI"]["worst_case"] < est["EI"]["worst_case"]
    bad = {**body, "gauges": 1}
    r = client.post("/v1/studies/link_compliance/analyze", json=bad)
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["gauges"]


def test_the_warm_up_builds_every_designable_studys_default_request() -> None:
    from caldoe.service import actions
    from caldoe.service.jobs.warm import _designable, default_request

    names = _designable()
    assert "link_compliance" in names and "precalibration" in names
    for name in names:  # a request that parses: none is skipped for its own body
        actions.parse(default_request(name))


def test_a_sweep_is_served_and_equals_the_analyses(client: TestClient) -> None:
    body = {
        "study": "precalibration",
        "sweep": {"axes": [{"name": "Y1", "values": [1200, 1500, 2500]}]},
    }
    r = client.post("/v1/studies/precalibration/sweep", json=body)
    assert r.status_code == 200, r.text
    points = r.json()["points"]
    assert [p["status"] for p in points] == ["lab", "ok", "ok"]  # Y1 >= 1400: focus
    for p in points:
        a = client.post(
            "/v1/studies/precalibration/analyze",
            json={"study": "precalibration", "setup": p["values"]},
        ).json()
        for name, e in a["estimates"].items():
            assert p["estimates"][name]["worst_case"] == pytest.approx(e["worst_case"], rel=1e-12)
    designed = client.post(
        "/v1/studies/precalibration/sweep",
        json={
            **body,
            "sweep": {**body["sweep"], "optimize_rest": True},
            "solver": {"starts": 2},
        },
    )
    assert designed.status_code == 200, designed.text
    first, *rest = designed.json()["points"]
    assert first["status"] == "infeasible" and first["estimates"] is None  # Y1 below focus
    assert all(p["status"] == "ok" and p["objective_value"] is not None for p in rest)
    bad = client.post(
        "/v1/studies/precalibration/sweep",
        json={**body, "sweep": {"axes": [{"name": "L", "start": 1}]}},
    )
    assert bad.status_code == 422 and bad.json()["errors"][0]["loc"][:3] == ["sweep", "axes", 0]
    assert "sweep" in client.get("/v1/studies").json()["data"][0]["actions"]


def test_figures_are_served_as_svg_and_png(client: TestClient) -> None:
    body = example("point.json")
    for kind in ("plan", "budget", "ellipses"):
        r = client.post(f"/v1/studies/point/figure?kind={kind}", json=body)
        assert r.status_code == 200, r.text
        assert r.headers["content-type"].startswith("image/svg+xml")
        assert r.text.lstrip().startswith("<?xml") and "<svg" in r.text
    r = client.post(
        "/v1/studies/precalibration/figure?kind=plan&action=optimize&format=png",
        json={"study": "precalibration", "solver": {"starts": 2}},
    )
    assert r.status_code == 200 and r.content[:8] == b"\x89PNG\r\n\x1a\n"
    swept = {
        "study": "precalibration",
        "sweep": {"axes": [{"name": "L", "start": 800, "stop": 2800, "num": 5}]},
    }
    r = client.post("/v1/studies/precalibration/figure?kind=sweep", json=swept)
    assert r.status_code == 200 and "<svg" in r.text
    bad = client.post(
        "/v1/studies/precalibration/figure?kind=sweep", json={"study": "precalibration"}
    )
    assert bad.status_code == 422 and bad.json()["errors"][0]["loc"] == ["sweep"]
    none = client.post(
        "/v1/studies/link_compliance/figure?kind=ellipses", json={"study": "link_compliance"}
    )
    assert none.status_code == 422 and "no confidence region" in none.text


def test_the_robot_studies_figures_are_served(client: TestClient) -> None:
    r = client.post(
        "/v1/studies/positioning_accuracy/figure",
        json={**example("positioning_accuracy.json"), "monte_carlo": None},
    )
    assert r.status_code == 200 and "<svg" in r.text
    body = {k: v for k, v in example("misalignment.json").items() if k != "workspace_maximum"}
    r = client.post("/v1/studies/misalignment/figure?kind=path", json=body)
    assert r.status_code == 200 and "<svg" in r.text
    no_path = {k: v for k, v in body.items() if k != "path"}
    r = client.post("/v1/studies/misalignment/figure?kind=path", json=no_path)
    assert r.status_code == 422 and "with a path" in r.text
