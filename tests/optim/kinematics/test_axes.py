"""Circle point analysis: axes from swept points, the chain they imply (thesis 4.3.2, A.3;
seed 003 II.C)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics import PUMA_READY, Robot, dh_offset_and_length, preset
from caldoe.optim.kinematics.axes import chain_from_axes, fit_circle

DEG = math.pi / 180


def misaligned_puma_in_the_lab() -> tuple[Robot, np.ndarray]:
    """A PUMA with Fig. 5.10-sized errors, skews included, 2.5 m in front of A."""
    puma = preset("puma560_thesis")
    rng = np.random.default_rng(8)
    p = puma.nominal_parameters.copy()
    for j in range(6):
        p[5 * j] += rng.uniform(-0.3, 0.3) * DEG
        p[5 * j + 1] += rng.uniform(-1, 1)
        p[5 * j + 2] += rng.uniform(-1, 1)
        p[5 * j + 3] += rng.uniform(-0.3, 0.3) * DEG
        p[5 * j + 4] += rng.uniform(-0.3, 0.3) * DEG
    base = np.eye(4)
    base[:3, :3] = np.array(
        [[math.cos(0.3), -math.sin(0.3), 0], [math.sin(0.3), math.cos(0.3), 0], [0, 0, 1]]
    )
    base[:3, 3] = [800.0, 2500.0, -300.0]
    robot = puma.with_parameters(p)
    return Robot(robot.links, base=base, tool=robot.tool, name="lab"), base


def frames(robot, q: np.ndarray) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    qs, ps = ca.SX.sym("q", robot.dof), ca.SX.sym("p", 5 * robot.dof)
    fn = ca.Function("f", [qs, ps], robot.link_frames(qs, ps))
    return [np.asarray(f) for f in fn(q, robot.nominal_parameters)]


def test_a_circle_from_three_points_gives_the_axis_and_centre() -> None:
    rng = np.random.default_rng(1)
    for _ in range(100):
        n = _unit(rng.normal(size=3))
        e1 = _unit(np.cross(n, rng.normal(size=3)))
        e2 = np.cross(n, e1)
        c, r = rng.uniform(-2000, 2000, 3), rng.uniform(100, 1200)
        phi = np.sort(rng.uniform(-np.pi, np.pi, 3))
        pts = c + r * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        fit = fit_circle(pts, phi)
        assert fit.centre == pytest.approx(c, abs=1e-8)
        assert fit.normal == pytest.approx(n, abs=1e-10)
        assert fit.radius == pytest.approx(r, rel=1e-10)
        assert fit.zero_direction == pytest.approx(e1, abs=1e-10)
    with pytest.raises(InvalidInput):
        fit_circle(pts, [0.1, 0.1, 0.1])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def test_circle_point_analysis_rebuilds_the_misaligned_puma() -> None:
    """Each joint swept through three positions about READY, the others locked; the fitted
    axes give a chain whose forward kinematics is the robot's at every pose."""
    robot, base = misaligned_puma_in_the_lab()
    ready = np.array(PUMA_READY) * DEG
    centres, normals = [], []
    for j in range(6):
        pts, angles = [], []
        for dphi in (-60 * DEG, 0.0, 60 * DEG):
            q = ready.copy()
            q[j] += dphi
            f = frames(robot, q)
            # a point on link j, 300 mm from the axis along the link frame's x
            pts.append((f[j + 1] @ np.array([300.0, 40.0, 25.0, 1.0]))[:3])
            angles.append(dphi)
        fit = fit_circle(np.array(pts), angles)
        centres.append(fit.centre)
        normals.append(fit.normal)
    f_ready = frames(robot, ready)
    measured = chain_from_axes(
        np.array(centres),
        np.array(normals),
        ready,
        f_ready[-1],
        base_x=base[:3, 0],
        tool=robot.tool,
    )
    assert measured.conventions[1] == "skew"  # axes 2 and 3 are parallel
    assert measured.conventions.count("skew") == 1
    rng = np.random.default_rng(2)
    for q in rng.uniform(-np.pi, np.pi, (50, 6)):
        want, got = robot.fk(q), measured.robot.fk(q)
        assert np.abs(got[:3, 3] - want[:3, 3]).max() < 1e-9
        assert np.abs(got[:3, :3] - want[:3, :3]).max() < 1e-11
    # The skew link stays on the physical link: a near the upper arm's 432 mm.
    link2 = measured.robot.links[1]
    assert abs(link2.a - robot.links[1].a) < 5.0 and link2.d == 0.0


def test_plain_dh_would_run_off_along_the_parallel_axes() -> None:
    """Seed 003 II.C: for the PUMA's parallel axes 2 and 3 the standard offset of their
    common normal is huge (it grows as 1/angle); the skew link keeps d = 0."""
    robot, _ = misaligned_puma_in_the_lab()
    f = frames(robot, np.array(PUMA_READY) * DEG)
    d_std, _ = dh_offset_and_length(f[1][:3, 3], f[1][:3, 2], f[2][:3, 3], f[2][:3, 2])
    assert abs(d_std) > 5_000.0
