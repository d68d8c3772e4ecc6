"""The network design served: REST, the CLI's table, a batch item, refusals that name the
field; the thesis pair as a served design."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.schemas import NetworkDesignResponse
from caldoe.service.http.app import create_app
from tests.optim.network_design.plans import thesis_pair, tracker_cell
from tests.service.conftest import make_settings


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    app = create_app(make_settings(tmp_path_factory.mktemp("netdesign")))
    with TestClient(app) as c:
        yield c


def test_a_tracker_cell_is_designed_with_its_trade_off(client: TestClient) -> None:
    """Three trackers round a robot cell, the trade-off over K on: the answer validates
    against its schema, the optimum beats the request's layout, every floor holds, the
    trade-off has a row per K and the best K's objective is the answer's."""
    body = tracker_cell(10, 3, trade_off=True, starts=2)
    r = client.post("/v1/studies/network_design/analyze", json=body)
    assert r.status_code == 200, r.text
    a = NetworkDesignResponse.model_validate(r.json())
    assert a.status == "optimal" and a.sight_lines_clear
    assert a.floors is not None and a.floors.holds
    assert a.initial is not None and a.initial.objective is not None
    assert a.objective.value is not None and a.objective.value < a.initial.objective
    assert [row.K for row in a.trade_off] == [1, 2, 3]
    assert a.trade_off[-1].objective == pytest.approx(a.objective.value)
    assert a.network is not None and len(a.network.targets) == 10
    assert a.active and all(isinstance(t, str) for t in a.active)


def test_the_thesis_pair_is_served_as_a_design(client: TestClient) -> None:
    r = client.post("/v1/studies/network_design/analyze", json=thesis_pair())
    assert r.status_code == 200, r.text
    a = r.json()
    assert a["objective"]["unit"] == "mm^2"
    assert a["objective"]["value"] == pytest.approx(4.2973e-4, rel=1e-4)


@pytest.mark.parametrize(
    ("change", "loc"),
    [
        (lambda b: b["stations"][0].update(region={"min": [0, 0]}), "stations.0.region"),
        (lambda b: b["floors"].update(r_min=1.5), "floors.r_min"),
        (lambda b: b.update(objective={"kind": "best"}), "objective.kind"),
        (
            lambda b: b["stations"][1].update(mount={"station": "S3"}),
            "stations.1.mount.station",
        ),
    ],
)
def test_a_bad_design_is_refused_naming_the_field(
    client: TestClient, change: Any, loc: str
) -> None:
    body = tracker_cell(6, 3)
    change(body)
    r = client.post("/v1/studies/network_design/analyze", json=body)
    assert r.status_code == 422, r.text
    assert loc in r.text


def test_the_cli_prints_the_design_table_and_a_batch_runs_it(tmp_path: Any) -> None:
    body = tracker_cell(8, 3, starts=2, floor_costs=True)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(body))
    out = subprocess.run(
        [sys.executable, "-m", "caldoe", "analyze", str(path), "--format", "table"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert "What holds the layout" in out.stdout and "Tighter floors" in out.stdout
    batch = tmp_path / "batch.json"
    batch.write_text(json.dumps({"requests": [{**thesis_pair(), "id": "pair"}]}))
    lines = tmp_path / "out.jsonl"
    done = subprocess.run(
        [sys.executable, "-m", "caldoe", "batch", str(batch), "--out", str(lines)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    (line,) = map(json.loads, lines.read_text().splitlines())
    assert line["status"] == "done" and line["result"]["status"] == "optimal"


@pytest.mark.parametrize(
    "name", ["network_design.json", "network_design_cell.json", "pose_design_tracker.json"]
)
def test_the_readmes_examples_are_valid_requests(name: str) -> None:
    from caldoe.schemas import REQUEST_MODELS
    from tests.service.conftest import EXAMPLES

    body = json.loads((EXAMPLES / name).read_text())
    REQUEST_MODELS[body["study"]].model_validate(body)
