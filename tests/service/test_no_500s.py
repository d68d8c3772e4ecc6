"""The four 500s and two kinds of accepted nonsense that issue 28 found, each now a 4xx
or a 503 that says what happened."""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.service.http.app import create_app
from caldoe.service.http.routes.pooled import worker_answer
from caldoe.service.jobs.worker import error_json, run_item

from .conftest import example, make_settings


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    app = create_app(make_settings(tmp_path_factory.mktemp("no500")), dispatch=False)
    with TestClient(app) as c:
        yield c


@pytest.fixture(scope="module")
def point_answer(client: TestClient) -> dict[str, Any]:
    body = example("point.json")
    body.pop("monte_carlo")
    r = client.post("/v1/studies/point/analyze", json=body)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


@pytest.mark.parametrize("fmt", ["svg", "json"])
def test_a_plan_whose_sight_lines_are_parallel_is_drawn_without_the_target(
    client: TestClient, point_answer: dict[str, Any], fmt: str
) -> None:
    answer = copy.deepcopy(point_answer)
    pre = answer["precalibration"]["estimates"]
    for o in answer["observations"]:  # alpha = gamma1, beta = gamma2: parallel sight lines
        if o["name"].startswith("alpha"):
            o["value"] = pre["gamma1"]["value"]
        elif o["name"].startswith("beta"):
            o["value"] = pre["gamma2"]["value"]
    r = client.post(f"/v1/figures/plan?format={fmt}", json=answer)
    assert r.status_code == 200, r.text
    if fmt == "json":
        kinds = {p["kind"] for layer in r.json()["layers"] for p in layer["points"]}
        assert kinds == {"theodolite"}  # A and B; no target at infinity
    # the untouched answer still draws its target
    r = client.post("/v1/figures/plan?format=json", json=point_answer)
    assert "target" in {p["kind"] for layer in r.json()["layers"] for p in layer["points"]}


def test_a_saved_answer_with_a_nan_is_refused_at_its_field(
    client: TestClient, point_answer: dict[str, Any]
) -> None:
    answer = copy.deepcopy(point_answer)
    answer["estimates"]["X"]["value"] = float("nan")
    body = json.dumps(answer, allow_nan=True)  # Python's JSON carries NaN; caldoe never does
    r = client.post("/v1/figures/plan", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    (e,) = r.json()["errors"]
    assert e["loc"] == ["estimates", "X", "value"] and "finite" in e["msg"]


@pytest.mark.parametrize(
    ("y", "words"),
    [(0.0, "in front of"), (5e-324, "parallel"), (-5.0, "in front of")],
)
def test_identification_refuses_a_point_on_or_behind_the_baseline(
    client: TestClient, y: float, words: str
) -> None:
    body = example("identification.json")
    body["measured"][0][1] = y
    r = client.post("/v1/studies/identification/analyze", json=body)
    assert r.status_code == 422, r.text
    (e,) = r.json()["errors"]
    assert e["loc"] == ["measured", "0"] and words in e["msg"]


def test_casadis_bad_alloc_under_the_memory_cap_is_a_memory_limit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from caldoe.service import actions

    def out_of_memory(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError(".../casadi/core/function.cpp: std::bad_alloc")

    monkeypatch.setattr(actions, "run", out_of_memory)
    ok, payload = run_item("optimize", json.dumps({"study": "precalibration"}), 10.0)
    assert not ok and json.loads(payload)["type"] == "memory_limit"
    assert worker_answer(ok, payload).status_code == 413
    # another RuntimeError stays an internal error, with its id
    monkeypatch.setattr(actions, "run", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("x")))
    ok, payload = run_item("optimize", json.dumps({"study": "precalibration"}), 10.0)
    assert json.loads(payload)["type"] == "internal_error"


def test_a_worker_that_died_under_a_request_is_a_503_with_an_id_and_retry_after() -> None:
    r = worker_answer(False, error_json("worker_crash", "the worker process died (SIGKILL)"))
    assert r.status_code == 503 and r.headers["retry-after"] == "1"
    body = json.loads(r.body)
    assert len(body["error_id"]) == 12 and body["error_id"] in body["detail"]


def test_a_real_worker_killed_mid_request_answers_503(tmp_path: Path) -> None:
    """A solve-pool worker SIGKILLed while it runs an optimize: 503, not a 500 with no id."""
    import os
    import signal
    import threading
    import time

    app = create_app(
        make_settings(tmp_path, max_concurrent_solves=1, request_time_limit_s=60.0),
        dispatch=False,
    )
    with TestClient(app) as c:
        pool = app.state.solve_pool
        body = {**example("link_parameters.json"), "solver": {"starts": 200, "agree": 0}}
        answers: list[Any] = []
        t = threading.Thread(
            target=lambda: answers.append(c.post("/v1/studies/link_parameters/optimize", json=body))
        )
        t.start()
        deadline = time.monotonic() + 60
        worker = pool._pool._workers[0]
        while time.monotonic() < deadline and not (worker._ready and not pool._free):
            time.sleep(0.05)
        time.sleep(1.0)  # inside the multistart
        os.kill(worker._proc.pid, signal.SIGKILL)
        t.join(60)
    (r,) = answers
    assert r.status_code == 503, r.text
    assert r.headers["retry-after"] == "1" and len(r.json()["error_id"]) == 12


def _raw(client: TestClient, path: str, body: bytes | str) -> Any:
    return client.post(path, content=body, headers={"content-type": "application/json"})


#: Issue 40's 500s and nameless 400s from raw bodies: each a 422 naming the body and why.
RAW_BODIES = {
    "deep-object": ('{"study":"point","setup":' + '{"a":' * 1100 + "1" + "}" * 1101, "too_deep"),
    "deep-array": ('{"study":"point","setup":' + "[" * 1100 + "1" + "]" * 1100 + "}", "too_deep"),
    "5000-digits": ('{"study":"point","coverage":' + "9" * 5000 + "}", "number_too_long"),
    "invalid-utf8": (b'{"study":"point","id":"\xff\xfe"}', "invalid_utf8"),
    "duplicate-key": ('{"study":"point","coverage":0.9,"coverage":0.95}', "duplicate_key"),
}


@pytest.mark.parametrize("case", list(RAW_BODIES))
def test_a_hostile_body_is_a_422_naming_the_body(client: TestClient, case: str) -> None:
    body, kind = RAW_BODIES[case]
    r = _raw(client, "/v1/studies/point/analyze", body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["errors"]
    assert error["loc"] == ["body"] and error["type"] == kind and error["msg"]


def test_a_network_design_where_no_station_moves_is_a_422_naming_the_stations(
    client: TestClient,
) -> None:
    body = example("network_design_cell.json")
    for s in body["stations"]:
        s.pop("region", None)
        s.pop("z_range", None)
    r = client.post("/v1/studies/network_design/analyze", json=body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["errors"]
    assert error["loc"] == ["stations"] and "no station moves" in error["msg"]


@pytest.mark.parametrize(
    ("case", "csv", "loc"),
    [
        ("cr-only", None, None),
        ("long-field", "x" * 200_000, ["observations_csv", "line5"]),
    ],
)
def test_a_csv_with_cr_line_ends_or_a_huge_field_is_no_500(
    client: TestClient, case: str, csv: str | None, loc: list[str] | None
) -> None:
    text = (Path(__file__).resolve().parents[2] / "examples" / "network_adjust.csv").read_text()
    if case == "cr-only":
        text = text.replace("\n", "\r")
    else:
        lines = text.splitlines()
        lines[4] = lines[4] + "," + csv  # type: ignore[operator]
        text = "\n".join(lines)
    body = {**example("network_adjust.json"), "observations_csv": text}
    r = client.post("/v1/studies/network/adjust", json=body)
    if loc is None:
        assert r.status_code == 200, r.text
        assert r.json()["status"] == "converged"
    else:
        assert r.status_code == 422, r.text
        assert r.json()["errors"][0]["loc"] == loc


@pytest.mark.parametrize(
    ("path", "allowed"),
    [("/v1/jobs", "GET, POST"), ("/v1/jobs/abc", "DELETE, GET"), ("/v1/health", "GET")],
)
def test_a_405_allows_every_method_of_the_path(client: TestClient, path: str, allowed: str) -> None:
    r = client.request("OPTIONS", path)
    assert r.status_code == 405 and r.headers["allow"] == allowed


@pytest.mark.parametrize(
    ("path", "change", "loc"),
    [
        ("/v1/studies/point/analyze", lambda b: b.update(coverage=False), ["coverage"]),
        (
            "/v1/studies/network/analyze",
            lambda b: b["targets"][3].update(X=True),
            ["targets", 3, "X"],
        ),
        (
            "/v1/studies/precalibration/optimize",
            lambda b: b["bounds"].update(L=[False, 3000]),
            ["bounds", "L", 0],
        ),
    ],
)
def test_a_boolean_for_a_number_is_refused_naming_it(
    client: TestClient, path: str, change: Any, loc: list[Any]
) -> None:
    name = {"point": "point_baseline.json", "network": "network_tracker.json"}.get(
        path.split("/")[3], "precalibration.json"
    )
    body = example(name)
    change(body)
    r = client.post(path, json=body)
    assert r.status_code == 422, r.text
    (error,) = r.json()["errors"]
    assert error["loc"] == loc and error["type"] == "number_expected"


def test_booleans_where_the_schema_has_booleans_pass() -> None:
    from caldoe.service.http.booleans import booleans_for_numbers, request_schema

    examples = Path(__file__).resolve().parents[2] / "examples"
    for p in sorted(examples.glob("*.json")):
        body = json.loads(p.read_text())
        path = "/v1/jobs" if "requests" in body else f"/v1/studies/{body['study']}/analyze"
        assert booleans_for_numbers(body, request_schema(path)) == [], p.name
    batch = json.loads((examples / "batch.json").read_text())
    batch["requests"][0]["coverage"] = True
    assert booleans_for_numbers(batch, request_schema("/v1/jobs")) == [["requests", 0, "coverage"]]
