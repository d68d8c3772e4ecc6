"""A real robot calibrated through the REST service and the CLI: the Barrett WAM's tracker
measurements (examples/wam, MIT licence), from the CSVs to the URDF and the report."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from caldoe.service.cli import main
from caldoe.service.http.app import create_app

from .conftest import make_settings

WAM = Path(__file__).resolve().parents[2] / "examples" / "wam"


def _body(**extra: Any) -> dict[str, Any]:
    body = json.loads((WAM / "robot.json").read_text())
    body["poses_csv"] = (WAM / "grid.csv").read_text()
    body["holdout_csv"] = (WAM / "holdout.csv").read_text()
    return {**body, **extra}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path_factory.mktemp("cal")))) as c:
        yield c


@pytest.fixture(scope="module")
def answer(client: TestClient) -> dict[str, Any]:
    r = client.post("/v1/studies/robot_calibration/analyze", json=_body())
    assert r.status_code == 200, r.text[:500]
    return r.json()


def test_the_wam_is_calibrated_and_validated_on_its_holdout(answer: dict[str, Any]) -> None:
    hold = answer["validation"]["holdout"]
    assert hold["before"]["mean_mm"] > 15.0  # the authors: 17.77 mm uncalibrated
    assert hold["after"]["mean_mm"] < 2.92  # their kinematic + neural-network hybrid
    assert answer["validation"]["kfold"]["after"]["mean_mm"] < 2.5
    assert answer["status"] == "converged" and answer["poses"]["used"] >= 200
    st = answer["statistics"]
    # the tracker's 15 um against millimetres of unmodelled error: the test fails, says so
    assert not st["global_test_passed"] and st["std_scaled"]
    assert any("global test fails" in w for w in answer["warnings"])
    assert answer["identifiability"]["condition_number"] > 1
    assert any("inseparable" in d["words"] for d in answer["identifiability"]["not_identified"])
    assert hold["conformity"]["statement"] in ("conforms", "does not conform", "inconclusive")
    assert answer["urdf"].startswith("<?xml") and "joint7" in answer["urdf"]
    assert answer["dh_csv"].splitlines()[0].startswith("joint,type,convention,theta_deg")


def test_a_prior_on_a_dependent_parameter_answers(client: TestClient) -> None:
    body = _body(prior_std={"beta1": 0.01, "theta3": 0.5}, validation={"kfold": 0})
    r = client.post("/v1/studies/robot_calibration/analyze", json=body)
    assert r.status_code == 200, r.text[:300]
    std = {p["name"]: p["std"] for p in r.json()["parameters"]}
    assert std["beta1"] is not None and std["theta3"] is not None


@pytest.mark.parametrize(
    ("change", "loc", "phrase"),
    [
        ({"prior_std": {"nonsense": 1.0}}, ["prior_std", "nonsense"], "unknown parameter"),
        (
            {"poses_csv": "pose,q1_deg,X_mm,Y_mm,Z_mm\nA,1,1,2,3\n"},
            ["poses_csv", "header"],
            "7 joints",
        ),
        ({"poses_csv": "pose,q1_gon\n"}, ["poses_csv", "header"], "unknown unit"),
        ({"weighting": "per_point"}, ["weighting"], "per_point needs"),
        (
            {
                "poses_csv": "pose,q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,q7_deg,X_mm,Y_mm,Z_mm"
                "\nA,1,2,3,4,5,6,7,500,0,300\n"
            },
            ["poses_csv"],
            "too few",
        ),
    ],
    ids=["unknown-prior", "joint-count", "unit", "per-point-without-uncertainty", "one-pose"],
)
def test_bad_input_is_refused_naming_the_field(
    client: TestClient, change: dict[str, Any], loc: list[str], phrase: str
) -> None:
    r = client.post("/v1/studies/robot_calibration/analyze", json=_body(**change))
    assert r.status_code == 422, r.text[:300]
    (error,) = r.json()["errors"]
    assert error["loc"] == loc and phrase in error["msg"], error


def test_poses_chosen_from_the_pool_by_index(client: TestClient) -> None:
    body = _body(selection={"count": 30, "criterion": "prediction"}, validation={"kfold": 0})
    r = client.post("/v1/studies/robot_calibration/analyze", json=body)
    assert r.status_code == 200, r.text[:300]
    a = r.json()
    assert len(a["selection"]["indices"]) == 30 == len(set(a["selection"]["indices"]))
    assert a["validation"]["not_selected"]["after"]["poses"] == 216 - 30


def test_the_cli_writes_the_answer_tables_urdf_and_report(tmp_path: Path, capsys) -> None:
    code = main(
        [
            "calibrate",
            str(WAM / "robot.json"),
            "--poses",
            str(WAM / "grid.csv"),
            "--holdout",
            str(WAM / "holdout.csv"),
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    for name in ("answer.json", "parameters.csv", "parameters.json", "robot.urdf", "report.html"):
        assert (tmp_path / name).stat().st_size > 0, name
    report = (tmp_path / "report.html").read_text()
    assert "Conformity" in report and "<svg" in report
    assert 'src="http' not in report and 'href="http' not in report  # offline
    assert "holdout" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("change", "loc"),
    [
        (
            {
                "validation": {"kfold": 20},
                "compliance": "none",
                "transmission": None,
                "poses_csv": "\n".join((WAM / "grid.csv").read_text().splitlines()[:18]) + "\n",
            },
            ["validation", "kfold"],
        ),
        # joint 1 turns about the vertical: gravity loads it with no torque, so its
        # compliance c1 moves no point
        ({"parameters": ["c1"], "validation": {"kfold": 0}}, ["parameters"]),
    ],
    ids=["more-folds-than-poses", "nothing-to-identify"],
)
def test_validation_and_parameter_refusals(
    client: TestClient, change: dict[str, Any], loc: list[str]
) -> None:
    r = client.post("/v1/studies/robot_calibration/analyze", json=_body(**change))
    assert r.status_code == 422, r.text[:300]
    assert r.json()["errors"][0]["loc"] == loc, r.text[:300]
