"""The inverse_kinematics study: corrected commands for a misaligned robot, plain data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics import preset
from caldoe.optim.studies.robot_input import misalignment_vector
from tests.service.conftest import example

RUN = ANALYSIS_STUDIES["inverse_kinematics"].run
MIS = {"a2": -1.0, "a3": -9.4, "d2": 5.4, "alpha2": 0.143, "alpha3": -0.107, "gamma2": 0.05}


def test_corrected_commands_put_the_real_tool_where_the_nominal_one_would_be() -> None:
    rng = np.random.default_rng(4)
    nominal = preset("puma560_thesis")
    real = nominal.with_parameters(
        nominal.nominal_parameters + misalignment_vector(nominal, MIS, "misalignments")
    )
    commands = rng.uniform(
        [-150, -150, 30, -150, 20, -150], [150, -30, 150, 150, 150, 150], (40, 6)
    )
    r = RUN(
        {
            "robot": "puma560_thesis",
            "misalignments": MIS,
            "target_joints": commands.tolist(),
            "configuration": {"elbow": "down"},
        }
    )
    solved = [i for i, s in enumerate(r["solutions"]) if s["status"] == "solved"]
    assert len(solved) >= 0.8 * len(commands)
    for i in solved:
        q = np.radians(r["solutions"][i]["joints"])
        want = nominal.fk(np.radians(commands[i]))
        assert real.fk(q)[:3, 3] == pytest.approx(want[:3, 3], abs=1e-9)
        assert real.fk(q)[:3, :3] == pytest.approx(want[:3, :3], abs=1e-12)
    assert sum(r["counts"].values()) == len(commands)
    assert r["configuration"] == {"arm": "right", "elbow": "down", "wrist": "positive"}


def test_points_for_a_three_joint_arm_and_left_handed_tool_frames() -> None:
    r = RUN(
        {
            "robot": "kermack_3dof",
            "targets": [{"position": [600.0, 200.0, 300.0]}, {"position": [5000.0, 0.0, 0.0]}],
            "configuration": {"arm": "left"},
        }
    )
    assert [s["status"] for s in r["solutions"]] == ["solved", "unreachable"]
    assert r["solutions"][1]["joints"] is None and not r["full_pose"]
    q = np.radians(r["solutions"][0]["joints"])
    assert preset("kermack_3dof").fk(q)[:3, 3] == pytest.approx([600, 200, 300], abs=1e-9)
    # The thesis's tool E makes the PUMA's tool frame left-handed: a valid target rotation.
    pose = preset("puma560_thesis").fk(np.radians([10, -80, 100, 10, 30, 0]))
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(-1.0)
    r = RUN(
        {
            "robot": "puma560_thesis",
            "targets": [{"position": pose[:3, 3].tolist(), "rotation": pose[:3, :3].tolist()}],
            "configuration": {"elbow": "down"},
        }
    )
    assert r["solutions"][0]["joints"] == pytest.approx([10, -80, 100, 10, 30, 0], abs=1e-9)


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (
            {"targets": [{"position": [1, 2, 3], "rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}]},
            "targets.0.rotation",
        ),
        ({"target_joints": [[0, 0, 0, 0, 0]]}, "target_joints.0"),
        (
            {"target_joints": [[0] * 6], "configuration": {"elbow": "sideways"}},
            "configuration.elbow",
        ),
        ({"target_joints": [[0] * 6], "misalignments": {"b2": 1.0}}, "misalignments.b2"),
        ({}, "targets"),
    ],
)
def test_bad_requests_name_the_field(extra: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as e:
        RUN({"robot": "puma560_thesis", **extra})
    assert e.value.field == field
    assert e.value.rule


#: Corke's PUMA 560 in standard DH, as examples/inverse_kinematics_dh.json types it (no
#: closed-form family), and the outside check's robot: the same without link 1's twist.
_CORKE_PUMA = example("inverse_kinematics_dh.json")["robot"]
_DH_ARM = {"links": [{**_CORKE_PUMA["links"][0], "alpha": 0}, *_CORKE_PUMA["links"][1:]]}


def _rotation_angle_deg(r_target: np.ndarray, r: np.ndarray) -> float:
    """The angle of R*^T R by scipy (its quaternion: accurate near zero, unlike arccos)."""
    from scipy.spatial.transform import Rotation

    return float(np.degrees(Rotation.from_matrix(r_target.T @ r).magnitude()))


def test_an_answer_half_a_turn_off_is_never_called_met() -> None:
    """Once, the orientation residual vee(R*^T R - R^T R*) let answers 180 degrees off pass
    as met (872 of 1,000 targets of this robot).  Every answer with joints is checked here
    by forward kinematics, the target's rotation angle included."""
    from caldoe.optim.catalogue import ANALYSIS_STUDIES
    from caldoe.optim.studies.robot_input import robot_from

    robot = robot_from(_DH_ARM, None)
    rng = np.random.default_rng(0)
    target_joints = [[-60.0, -60.0, -30.0, 90.0, 60.0, 120.0]] + rng.uniform(
        -170, 170, (60, 6)
    ).round(3).tolist()
    answer = ANALYSIS_STUDIES["inverse_kinematics"].run(
        {"study": "inverse_kinematics", "robot": _DH_ARM, "target_joints": target_joints}
    )
    carried = 0
    for q_target, sol in zip(target_joints, answer["solutions"], strict=True):
        if sol["joints"] is None:
            continue
        carried += 1
        want = robot.fk(np.radians(q_target))
        got = robot.fk(np.radians(sol["joints"]))
        assert np.linalg.norm(got[:3, 3] - want[:3, 3]) <= 1e-6
        assert _rotation_angle_deg(want[:3, :3], got[:3, :3]) * 3600 <= 1e-3
        assert sol["orientation_error_arcsec"] <= 1e-3
    first = answer["solutions"][0]
    assert first["joints"] is None or first["status"] in ("solved", "singular")


@pytest.mark.parametrize("arm", [_DH_ARM, _CORKE_PUMA], ids=["issue-arm", "corke-puma560"])
def test_robots_without_a_closed_form_are_solved_without_initial_joints(arm: dict) -> None:  # type: ignore[type-arg]
    """Issue 16 defect 4: outside the closed-form families the zero seed alone solved 102
    of 886 targets.  With the joint-space multistart, at least 99 % of 1,000 random targets
    are met without initial joints, every answer with joints meets its target by forward
    kinematics, and the answer claims no configuration it does not enforce."""
    from caldoe.optim.catalogue import ANALYSIS_STUDIES
    from caldoe.optim.studies.robot_input import robot_from

    robot = robot_from(arm, None)
    rng = np.random.default_rng(5)
    target_joints = rng.uniform(-180, 180, (1000, 6)).round(4).tolist()
    answer = ANALYSIS_STUDIES["inverse_kinematics"].run(
        {"study": "inverse_kinematics", "robot": arm, "target_joints": target_joints}
    )
    assert answer["configuration"] is None
    assert answer["seeded_by"].startswith("zero joints")
    met = 0
    for q_target, sol in zip(target_joints, answer["solutions"], strict=True):
        if sol["joints"] is None:
            continue
        met += 1
        want, got = robot.fk(np.radians(q_target)), robot.fk(np.radians(sol["joints"]))
        assert np.linalg.norm(got[:3, 3] - want[:3, 3]) <= 1e-6
        assert _rotation_angle_deg(want[:3, :3], got[:3, :3]) * 3600 <= 1e-3
    assert met >= 990


def test_targets_out_of_reach_are_called_unreachable() -> None:
    """Issue 16 defect 5: a 10 mm offset d2 keeps the Kermack arm's plane 10 mm off its z
    axis, so points nearer the axis are out of reach; they were called not_converged.  The
    multistart's ends, polished by least squares, agree on the closest approach."""
    from caldoe.optim.catalogue import ANALYSIS_STUDIES

    targets = [
        {"position": [r * math.cos(a), r * math.sin(a), 500.0]}
        for r in (0.5, 2.0, 5.0, 20.0)
        for a in (0.3, 2.0)
    ]
    answer = ANALYSIS_STUDIES["inverse_kinematics"].run(
        {"study": "inverse_kinematics", "robot": "kermack_3dof",
         "misalignments": {"d2": 10.0}, "targets": targets}
    )  # fmt: skip
    statuses = [s["status"] for s in answer["solutions"]]
    assert statuses[:6] == ["unreachable"] * 6
    assert statuses[6:] == ["solved"] * 2
    for target, sol in zip(targets[:6], answer["solutions"][:6], strict=True):
        r = math.hypot(*target["position"][:2])
        assert sol["position_error_mm"] == pytest.approx(10.0 - r, abs=1e-3)
