"""The identification and pose_design studies through plain data (degrees, mm)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from caldoe.optim.calibration.inputs import model_from
from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
IDENTIFY = ANALYSIS_STUDIES["identification"].run
DESIGN = ANALYSIS_STUDIES["pose_design"].run


def example(name: str) -> dict:  # type: ignore[type-arg]
    return json.loads((EXAMPLES / name).read_text())


def test_exact_points_give_the_parameters_back_through_the_study() -> None:
    req = example("identification.json")
    model = model_from(req)
    truth = model.nominal + np.linspace(-1.0, 1.0, len(model.identify))
    points = model.positions(np.radians(req["poses"]), truth)
    r = IDENTIFY({**req, "measured": points.tolist()})
    assert r["status"] == "identified" and r["residual_rms_mm"] < 1e-8
    values = np.array([p["value"] for p in r["parameters"]])
    assert values == pytest.approx(truth, abs=1e-6)
    assert [p["thesis_name"] for p in r["parameters"]][:5] == ["d1", "d2", "d3", "a1", "a2"]
    assert r["degrees_of_freedom"] == 3 * len(req["poses"]) - len(truth)


def test_the_example_is_consistent_with_its_noise() -> None:
    r = IDENTIFY(example("identification.json"))
    assert r["status"] == "identified" and r["invisible_points"] == 0
    # chi-square of 14 degrees of freedom: well inside its 0.1 %-99.9 % range.
    assert 3.0 < r["chi2"] < 37.0


def test_inseparable_parameters_are_named_in_the_answer() -> None:
    req = example("identification.json")
    r = IDENTIFY({**req, "parameters": ["d2", "d6", "Z_t", "X_c1"]})
    assert r["status"] == "rank_deficient"
    (combo,) = r["identifiability"]["combinations"]
    assert {combo["dependent"], *combo["base"]} == {"d6", "Z_t"}
    assert "inseparable" in combo["text"]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"measured": [[0.0, 0.0, 0.0]]}, "measured"),
        ({"parameters": ["q7"]}, "parameters.q7"),
        ({"poses": [[0.0, 1.0]]}, "poses"),
    ],
)
def test_bad_identification_requests_name_the_field(change: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as e:
        IDENTIFY({**example("identification.json"), **change})
    assert e.value.field == field


def test_pose_design_study_beats_the_thesis_poses() -> None:
    req = {**example("pose_design.json"), "candidates": {"count": 300, "seed": 1}, "poses": 8}
    r = DESIGN({**req, "refine": False})
    assert r["status"] == "optimal" and r["gap"] >= 0
    assert r["relaxation_bound"] >= r["steps"]["exchanged"]
    ours = {p["name"]: p["std"] for p in r["design"]["parameters"]}
    theirs = {p["name"]: p["std"] for p in r["comparison"]["parameters"]}
    assert r["design"]["values"]["A"] < r["comparison"]["values"]["A"]
    assert sum(ours.values()) < sum(theirs.values())
    assert len(r["poses"]) == 8 and r["candidates"]["given"] == 300


def test_pose_design_answers_at_its_time_limit() -> None:
    req = {**example("pose_design.json"), "candidates": {"count": 300}, "poses": 8}
    r = DESIGN({**req, "time_limit_s": 1e-4, "compare_poses": None})
    assert r["status"] in ("time_limit", "no_bound") and r["message"]
    assert len(r["poses"]) == 8


def test_invisible_compare_poses_are_refused_before_the_design_runs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import caldoe.optim.calibration.pose_design as study

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the design ran before the cheap check")

    monkeypatch.setattr(study, "design_poses", never)
    req = example("pose_design.json")
    # tool points about 2.7 m from theodolite A: a 2.9 m focus limit hides some of them
    req["theodolites"] = {**req["theodolites"], "min_focus_distance_mm": 2900}
    with pytest.raises(InvalidInput) as e:
        DESIGN(req)
    assert e.value.field == "compare_poses"


def test_the_equal_weighting_example_answers_with_a_bound_and_a_gap() -> None:
    """Clarabel stopped with InsufficientProgress on this request, which then answered
    no_bound with a null bound and gap; the first-order relaxation certifies its bound."""
    r = DESIGN({**example("pose_design.json"), "weighting": "equal"})
    assert r["status"] == "optimal", r["message"]
    assert r["solver"]["relaxation"] == "multiplicative+newton"
    assert r["relaxation_bound"] is not None and r["gap"] is not None
    assert 0 <= r["gap"] <= r["relaxation_bound"] - r["steps"]["rounded"]
    assert r["relaxation_bound"] >= r["steps"]["exchanged"] >= r["steps"]["greedy"]


def test_identification_with_tolerances_names_the_bound_it_holds() -> None:
    req = example("identification.json")
    free = IDENTIFY(req)
    moved = max(free["parameters"], key=lambda p: abs(p["value"] - p["nominal"]))
    name, nominal = moved["name"], moved["nominal"]
    held = IDENTIFY({**req, "bounds": {name: [nominal - 1e-3, nominal + 1e-3]}})
    assert held["active_bounds"] == [name]
    value = {p["name"]: p for p in held["parameters"]}[name]
    assert abs(value["value"] - nominal) == pytest.approx(1e-3, rel=1e-9) and value["std"] == 0
    with pytest.raises(InvalidInput) as e:
        IDENTIFY({**req, "bounds": {name: [nominal + 1.0, nominal + 2.0]}})
    assert e.value.field == f"bounds.{name}"
    with pytest.raises(InvalidInput) as e:
        IDENTIFY({**req, "prior_std": {"q7": 1.0}})
    assert e.value.field == "prior_std.q7"


def test_a_design_whose_relaxation_ended_short_is_never_called_optimal(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Issue 36 item 8: an E design of the UR5 answered "optimal" while its relaxation
    said "not_converged"; the relaxation's own ending is what the design says now."""
    import dataclasses

    import caldoe.optim.identification.design as design

    real = design.relax

    def short(*args: object, **kwargs: object) -> object:
        return dataclasses.replace(real(*args, **kwargs), status="not_converged")

    monkeypatch.setattr(design, "relax", short)
    req = {**example("pose_design.json"), "candidates": {"count": 200, "seed": 1}, "poses": 8}
    r = DESIGN({**req, "refine": False, "compare_poses": None})
    assert r["status"] == "not_certified" and "not_converged" in r["message"]
    assert r["solver"]["relaxation_status"] == "not_converged"


def test_a_measured_pool_is_chosen_from_by_index_and_never_refined() -> None:
    """Issue 36 item 8: given candidates are measured poses; the answer names them by index
    and keeps their joint values (refine is off unless asked)."""
    pool = DESIGN(
        {
            **example("pose_design.json"),
            "candidates": {"count": 120, "seed": 2},
            "poses": 8,
            "refine": False,
            "compare_poses": None,
        }
    )
    joints = [p["joints"] for p in pool["poses"]]
    given = {**example("pose_design.json"), "poses": 8, "compare_poses": None}
    given["candidates"] = {
        "joints": [list(j) for j in joints] + [[10.0 * k] * 6 for k in range(1, 30)]
    }
    r = DESIGN(given)
    assert r["solver"]["refinement_status"] == "not run"
    index = [p["candidate"] for p in r["poses"]]
    assert None not in index and len(set(index)) == 8
    for p in r["poses"]:
        assert p["joints"] == pytest.approx(given["candidates"]["joints"][p["candidate"]], abs=1e-9)
