"""Issue 40 item 6: requests that promise a partial answer at the time limit keep it: each
answers within the limit plus a second, with what it has (200) or a 422 time_limit naming
the field that sized the work, never a 504.  ``.ci/run`` runs this file again with four
busy loops on the cores, one request at a time (``-n 0``)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from caldoe.service.http.app import create_app

from .conftest import example, make_settings, wait_workers

LIMIT_S = 10.0


def _point_mc() -> tuple[str, dict[str, Any]]:
    return "point", {**example("point.json"), "monte_carlo": {"samples": 2_000_000}}


def _pose_design() -> tuple[str, dict[str, Any]]:
    return "pose_design", {**example("pose_design.json"), "candidates": {"count": 10_000}}


def _network_20k() -> tuple[str, dict[str, Any]]:
    rng = np.random.default_rng(0)
    body = example("network_tracker.json")
    body.pop("scale_bars", None)
    xyz = np.column_stack(
        [
            rng.uniform(1000, 4000, 20_000),
            rng.uniform(800, 3500, 20_000),
            rng.uniform(-500, 1000, 20_000),
        ]
    )
    body["targets"] = [
        {"name": f"T{i}", "X": float(x), "Y": float(y), "Z": float(z)}
        for i, (x, y, z) in enumerate(xyz)
    ]
    return "network", body


def _bar_candidates_200() -> tuple[str, dict[str, Any]]:
    body = example("network_design_cell.json")
    names = [t["name"] for t in body["targets"]]
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]][:200]
    body["scale_bar_candidates"] = [
        {"name": f"B{i}", "target_a": a, "target_b": b, "std_mm": 0.01}
        for i, (a, b) in enumerate(pairs)
    ]
    body["scale_bars_to_choose"] = 3
    return "network_design", body


CASES = {
    "point-monte-carlo-2M": _point_mc,
    "pose-design-10k-candidates": _pose_design,
    "network-20k-targets": _network_20k,
    "200-scale-bar-candidates": _bar_candidates_200,
}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings = make_settings(
        tmp_path_factory.mktemp("deadlines"), request_time_limit_s=LIMIT_S, max_concurrent_light=2
    )
    with TestClient(create_app(settings, dispatch=False)) as c:
        wait_workers(c)
        yield c


@pytest.mark.parametrize("case", list(CASES))
def test_a_promised_partial_answer_comes_within_the_limit_plus_a_second(
    client: TestClient, case: str
) -> None:
    study, body = CASES[case]()
    payload = json.dumps(body)
    t0 = time.monotonic()
    r = client.post(
        f"/v1/studies/{study}/analyze",
        content=payload,
        headers={"content-type": "application/json"},
    )
    elapsed = time.monotonic() - t0
    assert r.status_code in (200, 422), (r.status_code, r.text[:300])
    if r.status_code == 422:  # stopped at a loop sized by a field, which it names
        (error,) = r.json()["errors"]
        assert error["type"] == "time_limit" and error["loc"], error
    assert elapsed <= LIMIT_S + 1.0, f"{case}: answered in {elapsed:.1f} s"
    # the next heavy request finds a ready worker (a stopped one is replaced meanwhile)
    r2 = client.post("/v1/studies/precalibration/optimize", json=example("precalibration.json"))
    assert r2.status_code == 200, r2.text[:300]
