"""The dynamics study: seed 003 Table IV.1's comparison, uncertainty, refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput

RUN = ANALYSIS_STUDIES["dynamics"].run
EXAMPLE = json.loads(
    (Path(__file__).resolve().parents[3] / "examples" / "dynamics.json").read_text()
)
#: Seed 003 prints no end points for its Fig. III.5 line.  Chosen: a 90-degree waist turn
#: while the arm rises and stretches (joints (0, 20, -40) -> (90, 50, -80) degrees) over
#: 2 s.  Joint 1 then carries only inertial torque (it turns about the vertical), joints 2
#: and 3 the arm's weight, as on the seed's path, where joint 1's peak is the smallest.
PATH = {"end_joints": [90, 50, -80], "samples": 41, "duration_s": 2.0}
#: Table IV.1: the largest deviation of each joint, percent of its peak.
SEED_TABLE = {
    "a2": (0.72, 0.04, 0.08),
    "d2": (0.11, 0.10, 0.05),
    "alpha2": (2.40, 0.37, 0.10),
    "gamma2": (2.00, 0.33, 0.02),
    "all": (2.9, 0.10, 0.42),
}
ERRORS = {"a2": 0.25, "d2": 0.25, "alpha2": 1.0, "gamma2": 1.0}


def _run(misalignments: dict[str, float]) -> dict:  # type: ignore[type-arg]
    base = {"robot": "kermack_3dof", "joints": [0, 20, -40], "path": PATH}
    return RUN({**base, "misalignments": misalignments})


def test_table_iv_1_twist_and_skew_matter_most_and_joint_1_most_of_all(capsys) -> None:  # type: ignore[no-untyped-def]
    ours = {name: _run({name: value})["max_deviation_percent"] for name, value in ERRORS.items()}
    ours["all"] = _run(ERRORS)["max_deviation_percent"]
    with capsys.disabled():
        print("\nTable IV.1, max torque deviation in % of the joint's peak (caldoe | seed 003)")
        for name, seed in SEED_TABLE.items():
            mine = " ".join(f"{x:6.2f}" for x in ours[name])
            print(f"  {name:7s} {mine} | " + " ".join(f"{x:5.2f}" for x in seed))
    joint1 = {name: ours[name][0] for name in ERRORS}
    # the seed's ranking: twist and skew move the torques most
    assert min(joint1["alpha2"], joint1["gamma2"]) > max(joint1["a2"], joint1["d2"])
    # and joint 1 (its peak is the smallest: no gravity about the waist) the most
    for name in ("alpha2", "gamma2", "all"):
        assert ours[name][0] == max(ours[name])
    # the seed's conclusion: a few percent at most
    assert max(max(v) for v in ours.values()) < 10.0


def test_exact_parameters_give_the_ideal_torques_back_and_deviations_are_linear() -> None:
    tiny = _run({"alpha2": 1e-6})
    assert max(tiny["max_deviation"]) < 1e-5
    small, double = _run({"alpha2": 0.01}), _run({"alpha2": 0.02})
    ratio = np.array(double["max_deviation"]) / np.array(small["max_deviation"])
    assert ratio == pytest.approx(2.0, rel=1e-2)  # first order in a small misalignment


def test_the_torque_uncertainty_matches_a_monte_carlo_of_the_misalignments() -> None:
    cov = np.array([[0.04, 0.01], [0.01, 0.09]])  # deg^2
    req = {
        "robot": "kermack_3dof",
        "joints": [0, 20, -40],
        "path": {**PATH, "samples": 11},
        "misalignments": {"alpha2": 1e-9},
        "misalignment_covariance": {"names": ["alpha2", "gamma2"], "matrix": cov.tolist()},
    }
    r = RUN(req)
    predicted = np.array([s["torque_std"] for s in r["samples"]])
    rng = np.random.default_rng(0)
    draws = rng.multivariate_normal([0.0, 0.0], cov, 200)
    torques = []
    for a, g in draws:
        one = RUN(
            {**req, "misalignments": {"alpha2": a, "gamma2": g}, "misalignment_covariance": None}
        )
        torques.append([s["torque_misaligned"] for s in one["samples"]])
    spread = np.std(np.array(torques), axis=0)
    big = predicted > 1e-3 * predicted.max()
    # 200 draws estimate a standard deviation to about 5 %: 20 % is four of those
    assert np.allclose(spread[big], predicted[big], rtol=0.2)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"path": None}, "path"),
        ({"misalignments": {"q9": 1.0}}, "misalignments.q9"),
        ({"robot": "planar_2r"}, "inertia"),
        ({"path": {"end_joints": [90, 50, -80], "duration_s": -1}}, "path.duration_s"),
        ({"path": {"end_joints": [0, 0, 0, 0]}}, "path.end_joints"),
    ],
)
def test_bad_requests_name_the_field(change: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as e:
        RUN({**EXAMPLE, **change})
    assert e.value.field == field


def test_joint_samples_give_the_same_torques_as_the_line_they_sample() -> None:
    line = _run({"alpha2": 1.0})
    joints = [s["joints"] for s in line["samples"]]
    sampled = RUN(
        {
            "robot": "kermack_3dof",
            "joints": [0, 20, -40],
            "misalignments": {"alpha2": 1.0},
            "path": {"joint_samples": joints, "duration_s": 2.0},
        }
    )
    a = np.array([s["torque_ideal"] for s in line["samples"]])[5:-5]
    b = np.array([s["torque_ideal"] for s in sampled["samples"]])[5:-5]
    # second-order differences of 41 samples: within a few percent of the peak
    assert np.max(np.abs(a - b)) < 0.05 * np.abs(a).max()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (
            {"inertia": [{"mass_kg": 1, "inertia_kgm2": [[1, 2], [3]]}] * 3},
            "inertia.0.inertia_kgm2",
        ),
        ({"inertia": [{"mass_kg": 1, "inertia_kgm2": [1, 2, -3]}] * 3}, "inertia.0.inertia_kgm2"),
        ({"path": {"joint_samples": [[1, 2, 3], [1, 2]]}}, "path.joint_samples"),
        (
            {"misalignment_covariance": {"names": ["alpha2"], "matrix": [[1], [1, 2]]}},
            "misalignment_covariance.matrix",
        ),
    ],
)
def test_malformed_numbers_are_refused_on_their_field(change: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as e:
        RUN({**EXAMPLE, **change})
    assert e.value.field == field


def _driven(samples: int, drive: dict) -> dict:  # type: ignore[type-arg]
    base = {"robot": "kermack_3dof", "joints": [0, 20, -40], "misalignments": ERRORS}
    return RUN({**base, "path": {**PATH, "samples": samples}, "drive": drive})["drive"]


def test_the_driven_comparison_converges_with_the_time_step() -> None:
    """Open loop: the ideal robot's own drift from its plan (the torques held linear between
    samples) falls with the square of the step, while the misaligned robot's deviation from
    it settles: it is the misalignments' effect, not the integration's."""
    coarse, fine = _driven(201, {}), _driven(801, {})
    ratio = np.array(coarse["max_ideal_tracking_error"]) / np.array(
        fine["max_ideal_tracking_error"]
    )
    assert np.all(ratio > 10)  # (800 / 200)^2 = 16 for a second-order hold error
    np.testing.assert_allclose(fine["max_joint_deviation"], coarse["max_joint_deviation"], rtol=0.1)
    # open loop the arm falls away: a 1-degree twist error moves the joints by degrees
    assert max(fine["max_joint_deviation"]) > 1.0


def test_with_feedback_the_tool_deviation_is_the_kinematic_one() -> None:
    """A stiff joint PD law keeps the misaligned robot on the planned joints: what is left
    of the tool's deviation is the misaligned kinematics' (seed 003: the dynamic effect of
    misalignments is small), and ten times the gain leaves a tenth of the dynamic part (a
    PD law's error under a torque error: Delta tau / Kp)."""
    soft = _driven(41, {"kp": [500, 500, 500], "kd": [20, 20, 20]})
    stiff = _driven(41, {"kp": [5000, 5000, 5000], "kd": [100, 100, 100]})
    ratio = max(stiff["max_joint_deviation"]) / max(soft["max_joint_deviation"])
    assert 0.05 < ratio < 0.2
    assert max(soft["max_joint_deviation"]) < 1e-2  # degrees
    for d in (soft, stiff):
        assert d["max_tool_deviation_mm"] == pytest.approx(
            d["max_kinematic_tool_deviation_mm"], rel=0.05
        )
    assert soft["kp"] == [500, 500, 500] and len(soft["samples"]) == 41


def test_drive_gains_are_checked() -> None:
    with pytest.raises(InvalidInput) as err:
        _driven(41, {"kp": [1, 2]})
    assert err.value.field == "drive.kp"
