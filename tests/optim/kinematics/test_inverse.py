"""Inverse kinematics: closed forms of the ideal robots, damped Newton on misaligned ones."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.kinematics import Link, Robot, inverse_kinematics, preset
from caldoe.optim.kinematics.closed_form import configuration_measures, family_of, solve
from caldoe.optim.kinematics.presets import PUMA_READY

DEG = math.pi / 180


def misaligned_puma() -> Robot:
    """The thesis's PUMA with the Fig. 5.10 deviations as printed (a1 431.0, a2 -29.7,
    d1 154.5, d2 432.2, d3 56.4 mm; twists off by 0.01-0.32 deg) plus skews and small
    offsets: a misaligned robot to invert (the printed a1 is a misprint for 432.0, see
    tests/optim/studies/test_link_parameters.py, which does not matter here)."""
    r = preset("puma560_thesis")
    p = r.nominal_parameters.copy()
    for (link, key), value in {
        (2, "a"): 431.0,
        (3, "a"): -29.7,
        (2, "d"): 154.5,
        (4, "d"): 432.2,
        (6, "d"): 56.4,
        (1, "d"): 0.8,
        (3, "d"): -1.1,
        (4, "a"): 0.7,
        (5, "d"): 0.4,
    }.items():
        p[5 * (link - 1) + ("theta", "d", "a", "alpha", "gamma").index(key)] = value
    twist = (0.143, -0.107, -0.152, 0.166, -0.010, -0.322)
    skew = (0.0, 0.4, -0.3, 0.2, -0.2, 0.1)
    offset = (0.05, -0.1, 0.2, 0.1, 0.05, 0.3)
    for j in range(6):
        p[5 * j + 3] += twist[j] * DEG
        p[5 * j + 4] += skew[j] * DEG
        p[5 * j] += offset[j] * DEG
    return r.with_parameters(p, "misaligned PUMA")


def flags_of(robot: Robot, qs: np.ndarray) -> np.ndarray:
    """The (arm, elbow, wrist) flags of each pose, read off its geometry."""
    fam = family_of(robot)
    assert fam is not None
    q = ca.SX.sym("q", robot.dof)
    p = ca.SX.sym("p", 5 * robot.dof)
    fn = ca.Function("flags", [q, p], [configuration_measures(fam.name, robot, q, p)])
    (meas,) = evaluate_rows(fn, qs, np.tile(robot.nominal_parameters, (qs.shape[0], 1)))
    return np.where(meas >= 0, 1.0, -1.0)


def test_closed_forms_invert_the_ideal_robots_in_every_configuration() -> None:
    rng = np.random.default_rng(5)
    for name in ("puma560_thesis", "kermack_3dof", "spatial_3r", "planar_2r"):
        robot = preset(name)
        fam = family_of(robot)
        assert fam is not None and fam.ideal.nominal_parameters == pytest.approx(
            robot.nominal_parameters
        )
        qs = rng.uniform(-math.pi, math.pi, (500, robot.dof))
        flags = flags_of(robot, qs)
        poses = np.array([robot.fk(q) for q in qs])
        targets = poses if robot.dof >= 6 else poses[:, :3, 3]
        cf = solve(fam, targets, flags[:, 0], flags[:, 1], flags[:, 2])
        back = np.array([robot.fk(q) for q in cf.joints])
        assert np.abs(back[:, :3, 3] - poses[:, :3, 3]).max() < 1e-8
        if robot.dof >= 6:
            assert np.abs(back[:, :3, :3] - poses[:, :3, :3]).max() < 1e-10
        # The flags select the branch: the answer carries the flags that were asked for.
        got = flags_of(robot, cf.joints)
        assert np.array_equal(got[:, :2], flags[:, :2]), name


def test_the_puma_has_eight_distinct_solutions() -> None:
    robot = preset("puma560_thesis")
    q = np.array([0.3, -1.2, 1.9, 0.4, 0.8, -0.5])
    pose = robot.fk(q)
    sols = []
    for arm in (1, -1):
        for elbow in (1, -1):
            for wrist in (1, -1):
                ik = inverse_kinematics(robot, pose, arm=arm, elbow=elbow, wrist=wrist)
                assert ik.status == ["solved"], (arm, elbow, wrist, ik.status)
                assert ik.configuration[0].tolist() == [arm, elbow, wrist]
                assert np.abs(robot.fk(ik.joints[0]) - pose).max() < 1e-9
                sols.append(ik.joints[0])
    d = np.abs(np.array(sols)[:, None] - np.array(sols)[None]).max(axis=2)
    assert np.all(d[~np.eye(8, dtype=bool)] > 1e-3)


def test_ten_thousand_round_trips_on_a_misaligned_puma() -> None:
    """Random poses of the misaligned PUMA, away from the singular sets (relative Jacobian
    conditioning at least 1e-3): every one is met to 1e-9 mm in the asked configuration."""
    robot = misaligned_puma()
    fam = family_of(robot)
    assert fam is not None and fam.name == "puma"
    rng = np.random.default_rng(7)
    qs = rng.uniform(-math.pi, math.pi, (11_000, 6))
    flags = flags_of(robot, qs)
    poses = np.array([robot.fk(q) for q in qs])
    # Conditioning of each pose (position rows and scaled orientation rows).
    ik_true = inverse_kinematics(robot, poses, initial=qs, max_iter=0)
    keep = np.flatnonzero(ik_true.condition >= 1e-3)[:10_000]
    assert keep.size == 10_000
    ik = inverse_kinematics(
        robot, poses[keep], arm=flags[keep, 0], elbow=flags[keep, 1], wrist=flags[keep, 2]
    )
    assert ik.seeded_by == "closed form (puma)"
    assert ik.status.count("solved") == 10_000
    back = np.array([robot.fk(q) for q in ik.joints])
    assert np.abs(back[:, :3, 3] - poses[keep, :3, 3]).max() < 1e-9
    assert np.abs(back[:, :3, :3] - poses[keep, :3, :3]).max() < 1e-12
    assert np.array_equal(ik.configuration, flags[keep])
    assert np.median(ik.iterations) <= 3


def test_near_singular_sets_a_status_and_never_a_wrong_pose() -> None:
    """Seed 003 Fig. III.2: on the z axis the waist angle is undetermined."""
    arm3 = preset("kermack_3dof")
    p = arm3.nominal_parameters.copy()
    p[3] += 0.2 * DEG  # twist of link 1
    p[5 + 4] += 0.3 * DEG  # skew of link 2
    real = arm3.with_parameters(p)
    on_axis = np.array([[0.0, 0.0, z] for z in (200.0, 500.0, -300.0)])
    near_axis = on_axis + np.array([1e-7, 0.0, 0.0])
    targets = np.vstack([on_axis, near_axis])
    ik = inverse_kinematics(real, targets)
    for i, status in enumerate(ik.status):
        assert status != "solved"
        if ik.found[i]:
            assert np.linalg.norm(real.fk(ik.joints[i])[:3, 3] - targets[i]) < 1e-9
        else:
            assert np.all(np.isnan(ik.joints[i]))
    # The PUMA's wrist centre cannot come nearer its z axis than the shoulder offset d1.
    puma = misaligned_puma()
    pose = puma.fk(np.array(PUMA_READY) * DEG)
    pose[:3, 3] = [0.0, 0.0, pose[2, 3]]
    ik = inverse_kinematics(puma, pose)
    assert ik.status[0] in ("unreachable", "singular", "not_converged") and not ik.found[0]


def test_unreachable_and_joint_limits_are_statuses() -> None:
    arm3 = preset("kermack_3dof")
    far = np.array([[2000.0, 0.0, 0.0]])
    ik = inverse_kinematics(arm3, far)
    assert ik.status == ["unreachable"] and not ik.found[0]
    q = np.array([0.2, 0.9, -1.2])
    target = arm3.fk(q)[:3, 3][None]
    limits = np.array([[-1.0, 1.0], [-0.5, 0.5], [-2.0, 0.0]])  # joint 2's answer is 0.9
    ik = inverse_kinematics(arm3, target, elbow=1, limits=limits)
    assert ik.status == ["outside_limits"] and not ik.found[0]
    # with joint 3 free to turn positive, the multistart finds the elbow-down answer inside
    # the limits: the target is met, but not in the configuration asked for
    limits[2, 1] = 2.0
    ik = inverse_kinematics(arm3, target, elbow=1, limits=limits)
    assert ik.status == ["configuration_changed"] and not ik.found[0]
    down = inverse_kinematics(arm3, target, elbow=-1, limits=limits)
    assert down.status == ["solved"]
    np.testing.assert_allclose(arm3.fk(down.joints[0])[:3, 3], target[0], atol=1e-9)
    ok = inverse_kinematics(arm3, target, elbow=1, limits=np.array([[-1, 1], [0, 1.2], [-2, 0]]))
    assert ok.status == ["solved"] and ok.joints[0] == pytest.approx(q, abs=1e-10)


def test_a_robot_without_closed_form_needs_only_a_start() -> None:
    rng = np.random.default_rng(3)
    links = tuple(
        Link(
            theta=rng.uniform(-1, 1),
            d=rng.uniform(-200, 200),
            a=rng.uniform(100, 400),
            alpha=rng.uniform(-1.5, 1.5),
            gamma=rng.uniform(-0.1, 0.1),
        )
        for _ in range(6)
    )
    robot = Robot(links)
    assert family_of(robot) is None
    qs = rng.uniform(-math.pi, math.pi, (50, 6))
    poses = np.array([robot.fk(q) for q in qs])
    ik = inverse_kinematics(robot, poses, initial=qs + rng.normal(0, 0.05, qs.shape))
    assert ik.seeded_by == "initial joints"
    met = ik.found
    assert met.mean() > 0.9
    back = np.array([robot.fk(q) for q in ik.joints[met]])
    assert np.abs(back[:, :3, 3] - poses[met, :3, 3]).max() < 1e-9


def test_bad_input_names_the_field() -> None:
    puma = preset("puma560_thesis")
    with pytest.raises(InvalidInput) as e:
        inverse_kinematics(puma, np.zeros((3,)))
    assert e.value.field == "targets"
    with pytest.raises(InvalidInput) as e:
        inverse_kinematics(puma, np.eye(4), arm=0)
    assert e.value.field == "configuration.arm"
    with pytest.raises(InvalidInput) as e:
        inverse_kinematics(puma, np.eye(4), limits=np.zeros((5, 2)))
    assert e.value.field == "joint_limits"


def test_targets_solved_in_blocks_answer_as_one_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    """The deadline is checked between blocks of targets; the blocks' answers join into the
    one-batch answer, per-target flags, statuses and the multistart count included."""
    from caldoe.optim.kinematics import inverse

    arm3 = preset("kermack_3dof")
    rng = np.random.default_rng(11)
    qs = rng.uniform(-2.5, 2.5, (9, 3))
    targets = np.vstack([[arm3.fk(q)[:3, 3] for q in qs], [[2000.0, 0.0, 0.0]] * 2])
    elbow = np.where(np.arange(11) % 2, 1, -1)
    one = inverse_kinematics(arm3, targets, elbow=elbow)
    monkeypatch.setattr(inverse, "BLOCK", 4)
    blocks = inverse_kinematics(arm3, targets, elbow=elbow)
    np.testing.assert_array_equal(blocks.joints, one.joints)
    assert blocks.status == one.status and "unreachable" in one.status
    np.testing.assert_array_equal(blocks.configuration, one.configuration)
    np.testing.assert_array_equal(blocks.iterations, one.iterations)
    assert blocks.seeded_by == one.seeded_by and "multistart for 2 target(s)" in one.seeded_by
