"""Issue 40 item 9: what should never start work is refused by the request's schema (a
422 naming the field) before a worker sees it; and the single-field rules are in the
JSON Schema, where a generated client or a form can read them."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.schemas import REQUEST_MODELS
from caldoe.service.http.app import create_app

from .conftest import example, make_settings


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    # no pool is needed: every case here is refused before a worker would run it
    app = create_app(make_settings(tmp_path_factory.mktemp("before")), dispatch=False)
    with TestClient(app) as c:
        yield c


def _cell(change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    body = example("network_design_cell.json")
    change(body)
    return body


def _bars(b: dict[str, Any], choose: int, ends: tuple[int, int] = (0, 1), n: int = 1) -> None:
    a, c = (b["targets"][i]["name"] for i in ends)
    b["scale_bar_candidates"] = [
        {"name": f"B{i}", "target_a": a, "target_b": c, "std_mm": 0.01} for i in range(n)
    ]
    b["scale_bars_to_choose"] = choose


CASES = {
    "zero-direction": (
        "network_design",
        _cell(lambda b: b.update(objective={"kind": "worst_direction", "direction": [0, 0, 0]})),
        ["objective", "direction"],
        "zero vector",
    ),
    "equal-bar-ends": (
        "network_design",
        _cell(lambda b: _bars(b, 1, (0, 0))),
        ["scale_bar_candidates", 0, "target_b"],
        "two different targets",
    ),
    "choose-above-candidates": (
        "network_design",
        _cell(lambda b: _bars(b, 3)),
        ["scale_bars_to_choose"],
        "more than the 1",
    ),
    "duplicate-bar-names": (
        "network_design",
        _cell(lambda b: (_bars(b, 1, n=2), b["scale_bar_candidates"][1].update(name="B0"))),
        ["scale_bar_candidates"],
        "given twice",
    ),
    "precalibration-L-zero": (
        "precalibration",
        {**example("precalibration.json"), "setup": {"L": 0}},
        ["setup", "L"],
        "> 0",
    ),
    "empty-parameter-name": (
        "pose_design",
        {**example("pose_design.json"), "parameters": [""]},
        ["parameters", 0],
        "at least 1 characters",
    ),
    "empty-error-series": (
        "transmission_error",
        {**example("transmission_error.json"), "error_deg": []},
        ["error_deg"],
        "at least 1 items",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_refused_by_the_schema_naming_the_field(client: TestClient, case: str) -> None:
    study, body, loc, phrase = CASES[case]
    r = client.post(f"/v1/studies/{study}/analyze", json=body)
    assert r.status_code == 422, r.text
    errors = r.json()["errors"]
    assert any(e["loc"] == loc and phrase in e["msg"] for e in errors), errors


def test_a_network_monte_carlo_over_the_work_limit_is_refused_before_the_design(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from caldoe.optim import budget
    from caldoe.optim.errors import InvalidInput
    from caldoe.optim.network_design import study

    def no_design(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the design ran before the Monte Carlo was admitted")

    monkeypatch.setattr(study, "design", no_design)
    body = {**example("network_design_cell.json"), "monte_carlo": {"samples": 100_000}}
    with budget.work_limit(5e7), pytest.raises(InvalidInput) as info:
        study.run(body)
    assert info.value.field == "monte_carlo.samples"


def test_the_single_field_rules_are_in_the_json_schema() -> None:
    pre = REQUEST_MODELS["precalibration"].model_json_schema()
    setup = pre["$defs"]["PrecalibrationSetup"]["properties"]["L"]["anyOf"][0]
    assert setup["exclusiveMinimum"] == 0
    pose = REQUEST_MODELS["pose_design"].model_json_schema()["properties"]["parameters"]
    assert pose["anyOf"][0]["items"]["minLength"] == 1
    te = REQUEST_MODELS["transmission_error"].model_json_schema()["properties"]["error_deg"]
    assert te["anyOf"][0]["minItems"] == 1
