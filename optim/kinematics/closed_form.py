"""Closed-form inverse kinematics of ideal robots, and the configuration flags.

Seed 001 section 3.2 picks one of the PUMA 560's eight solutions with three flags: the arm
(K1, right or left), the elbow (K2, up or down) and the wrist (K3, joint 5 positive or
negative).  Here each flag is read off the geometry of a pose, so it means the same thing on
the ideal robot, where the closed form below gives the joints, and on the real
(misaligned) robot, where :mod:`optim.kinematics.inverse` refines them:

* ``arm = +1`` ("right") when the wrist centre ``W`` lies on the +x1 side of the shoulder:
  ``(W - O1) . x1 >= 0``;
* ``elbow = +1`` ("up") when the elbow (the origin of frame 2) lies above the line from the
  shoulder to ``W``, "above" meaning along the joint-1 axis ``z0`` with the arm seen from
  its reaching side ``f = arm * x1``: ``((E - S) x (W - E)) . (f x z0) < 0``;
* ``wrist = +1`` when ``sin(theta5) >= 0`` (the thesis's "joint 5 angle positive").

Families with a closed form (Paul 1981; the twists in degrees):

* ``puma`` — six revolute joints with twists (-90, 180, 90, -90, 90, 0), ``d1, a1`` on link
  2, ``a2`` on link 3, ``d2`` on link 4 and ``d3`` on link 6: seed 001 Fig. 3.5;
* ``elbow`` — three revolute joints with twists (+-90, 0, 0) and lengths on links 2 and 3
  (seed 003 Fig. III.1, seed 002 eq. 31): the tool point only;
* ``planar`` — two revolute joints with twist 0 (seed 002 eq. 13): the point in the plane,
  ``elbow = +1`` when the arm bends counter-clockwise.

A misaligned robot belongs to the family of its *ideal*: the structure's twists, no skew,
and zeros where the structure has them.  Its closed form seeds the numerical solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import PARAMETERS, Robot

_H = math.pi / 2
#: The parameters a family fixes: (link, parameter) -> value (rad or mm).
_STRUCTURES: dict[str, dict[tuple[int, str], float]] = {
    "puma": {
        **{(j, "alpha"): v for j, v in enumerate((-_H, math.pi, _H, -_H, _H, 0.0))},
        **{(j, "gamma"): 0.0 for j in range(6)},
        (0, "d"): 0.0,
        (0, "a"): 0.0,
        (2, "d"): 0.0,
        (3, "a"): 0.0,
        (4, "d"): 0.0,
        (4, "a"): 0.0,
        (5, "a"): 0.0,
    },
    "elbow": {
        (0, "a"): 0.0,
        (1, "d"): 0.0,
        (2, "d"): 0.0,
        (1, "alpha"): 0.0,
        (2, "alpha"): 0.0,
        **{(j, "gamma"): 0.0 for j in range(3)},
    },
    "planar": {(j, k): 0.0 for j in range(2) for k in ("alpha", "gamma")},
}
_DOF = {"puma": 6, "elbow": 3, "planar": 2}


@dataclass(frozen=True, eq=False)
class Family:
    """A robot's closed-form family and its ideal robot (same lengths, exact structure)."""

    name: str
    ideal: Robot


def family_of(robot: Robot, angle_tol: float = math.radians(2.0), length_tol: float = 5.0):
    """The closed-form family whose structure ``robot`` has within the tolerances (rad, mm),
    or ``None``.  Misalignments larger than the tolerances leave no closed form to seed
    from; the numerical solver then needs initial joints."""
    if any(link.type != "revolute" for link in robot.links):
        return None
    if any(link.convention == "craig" for link in robot.links):
        return None  # the families are written in standard DH (with seed 003's skew)
    p = robot.nominal_parameters.copy()
    for name, fixed in _STRUCTURES.items():
        if robot.dof != _DOF[name]:
            continue
        ok = True
        for (j, key), value in fixed.items():
            i = 5 * j + PARAMETERS.index(key)
            tol = length_tol if key in ("a", "d") else angle_tol
            if abs(_wrap(p[i] - value) if key not in ("a", "d") else p[i] - value) > tol:
                ok = False
                break
        if name == "elbow":
            ok = ok and abs(abs(p[PARAMETERS.index("alpha")]) - _H) <= angle_tol
            ok = ok and np.allclose(robot.tool[1:3, 3], 0.0, atol=1e-12)
        if name == "planar":
            ok = ok and np.allclose(robot.tool[:3, 3], 0.0, atol=1e-12)
        if not ok:
            continue
        ideal = p.copy()
        for (j, key), value in fixed.items():
            ideal[5 * j + PARAMETERS.index(key)] = value
        if name == "elbow":
            i = PARAMETERS.index("alpha")
            ideal[i] = math.copysign(_H, p[i])
        return Family(name, robot.with_parameters(ideal, name=f"{robot.name} (ideal)"))
    return None


def _wrap(x: FloatArray | float) -> FloatArray | float:
    return (np.asarray(x) + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class ClosedForm:
    """Joint values of the ideal robot for each target (rad), and what held."""

    joints: FloatArray  # (N, dof)
    reachable: FloatArray  # (N,) bool: the ideal robot reaches the target
    degenerate: FloatArray  # (N,) bool: on a singular set (z axis, wrist aligned)


def solve(
    family: Family, targets: FloatArray, arm: FloatArray, elbow: FloatArray, wrist: FloatArray
) -> ClosedForm:
    """The ideal robot's joints for world targets: (N, 4, 4) poses for ``puma``, (N, 3)
    points (or poses, whose translation is used) for the others."""
    robot = family.ideal
    targets = np.asarray(targets, dtype=float)
    binv = np.linalg.inv(robot.base)
    if targets.ndim == 3:
        local = binv @ targets
    else:
        pts = np.concatenate([targets, np.ones((targets.shape[0], 1))], axis=1)
        local = (pts @ binv.T)[:, :, None]
    offsets = robot.nominal_parameters[0::5]
    par = {
        f"{k}{j + 1}": v
        for j, link in enumerate(robot.links)
        for k, v in zip(PARAMETERS, link.values, strict=True)
    }
    if family.name == "puma":
        theta, reach, degen = _puma(local @ np.linalg.inv(robot.tool), par, arm, elbow, wrist)
    elif family.name == "elbow":
        tool_x = float(robot.tool[0, 3])
        theta, reach, degen = _elbow(local[:, :3, -1], par, tool_x, arm, elbow)
    else:
        theta, reach, degen = _planar(local[:, :3, -1], par, elbow)
    return ClosedForm(_wrap(theta - offsets), reach, degen)


def _puma(flange, par, arm, elbow, wrist):
    """Seed 001 Fig. 3.5: the wrist centre, then joints 1-3 (shoulder offset d1, a planar
    two-link arm of a1 and sqrt(a2^2 + d2^2)), then Z-Y-Z Euler angles of the wrist."""
    a1, d1, a2, d2, d3 = par["a2"], par["d2"], par["a3"], par["d4"], par["d6"]
    w = flange[:, :3, 3] - d3 * flange[:, :3, 2]
    r = np.hypot(w[:, 0], w[:, 1])
    phi = np.arctan2(w[:, 1], w[:, 0])
    reach = r >= abs(d1)
    s = np.arcsin(_inside(d1 / np.maximum(r, 1e-300)))
    t1 = np.where(arm > 0, phi - s, phi - math.pi + s)
    c1, s1 = np.cos(t1), np.sin(t1)
    u = w[:, 0] * c1 + w[:, 1] * s1
    v = -w[:, 2]
    ell, delta = math.hypot(a2, d2), math.atan2(d2, a2)
    big_d = (u**2 + v**2 - a1**2 - ell**2) / (2 * a1 * ell)
    reach &= np.abs(big_d) <= 1.0
    psi = arm * elbow * np.arccos(_inside(big_d))
    t3 = delta - psi
    t2 = np.arctan2(v, u) - np.arctan2(ell * np.sin(psi), a1 + ell * np.cos(psi))
    r3 = _rz(t1) @ _rx(-_H) @ _rz(t2) @ _rx(math.pi) @ _rz(t3) @ _rx(_H)
    m = np.swapaxes(r3, 1, 2) @ flange[:, :3, :3]
    sin5 = np.hypot(m[:, 0, 2], m[:, 1, 2])
    t5 = wrist * np.arctan2(sin5, m[:, 2, 2])
    t4 = np.where(
        wrist > 0, np.arctan2(m[:, 1, 2], m[:, 0, 2]), np.arctan2(-m[:, 1, 2], -m[:, 0, 2])
    )
    t6 = np.where(
        wrist > 0, np.arctan2(m[:, 2, 1], -m[:, 2, 0]), np.arctan2(-m[:, 2, 1], m[:, 2, 0])
    )
    aligned = sin5 < 1e-12
    # Joints 4 and 6 turn about one axis: keep joint 4 at zero, give joint 6 the sum.
    t4 = np.where(aligned, 0.0, t4)
    t6 = np.where(aligned, np.arctan2(m[:, 1, 0], m[:, 0, 0]) * np.sign(m[:, 2, 2]), t6)
    theta = np.stack([t1, t2, t3, t4, t5, t6], axis=1)
    return theta, reach, aligned | (np.abs(r - abs(d1)) < 1e-9)


def _elbow(p, par, tool_x, arm, elbow):
    """Seed 003 Fig. III.1: the waist points the arm's plane at the target, then a planar
    two-link arm of a2 and a3 (plus the tool's reach along x3)."""
    a2, a3, h, alpha1 = par["a2"], par["a3"] + tool_x, par["d1"], par["alpha1"]
    x, y, z = p[:, 0], p[:, 1], p[:, 2] - h
    r = np.hypot(x, y)
    t1 = np.arctan2(y, x) + np.where(arm > 0, 0.0, math.pi)
    u = x * np.cos(t1) + y * np.sin(t1)
    v = math.sin(alpha1) * z
    big_d = (u**2 + v**2 - a2**2 - a3**2) / (2 * a2 * a3)
    reach = np.abs(big_d) <= 1.0
    t3 = -math.copysign(1.0, alpha1) * arm * elbow * np.arccos(_inside(big_d))
    t2 = np.arctan2(v, u) - np.arctan2(a3 * np.sin(t3), a2 + a3 * np.cos(t3))
    return np.stack([t1, t2, t3], axis=1), reach, r < 1e-9


def _planar(p, par, elbow):
    """Seed 002 eq. (13): the two-link arm in its plane."""
    a1, a2 = par["a1"], par["a2"]
    x, y = p[:, 0], p[:, 1]
    big_d = (x**2 + y**2 - a1**2 - a2**2) / (2 * a1 * a2)
    reach = np.abs(big_d) <= 1.0
    t2 = elbow * np.arccos(_inside(big_d))
    t1 = np.arctan2(y, x) - np.arctan2(a2 * np.sin(t2), a1 + a2 * np.cos(t2))
    return np.stack([t1, t2], axis=1), reach, np.hypot(x, y) < 1e-9


def _inside(c: FloatArray, margin: float = 1e-4) -> FloatArray:
    """A cosine (or sine) kept just inside [-1, 1]: an out-of-reach target gets the joints
    of a slightly bent arm in the requested configuration, not the stretched (singular) one,
    so the numerical refinement starts on the right side of the fold."""
    return np.where(np.abs(c) > 1.0, np.sign(c) * (1.0 - margin), c)


def _rz(t: FloatArray) -> FloatArray:
    c, s = np.cos(t), np.sin(t)
    out = np.zeros((t.size, 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out


def _rx(t: float) -> FloatArray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def configuration_measures(family_name: str, robot: Robot, q: ca.SX, p: ca.SX) -> ca.SX:
    """Three numbers whose signs are the (arm, elbow, wrist) flags of the pose ``q`` of
    ``robot`` (with parameters ``p``), by the geometric definitions of this module."""
    frames = robot.link_frames(q, p)
    origin = [f[:3, 3] for f in frames]
    tool_point = (frames[-1] @ ca.SX(robot.tool))[:3, 3]
    z0 = frames[0][:3, 2]
    if family_name == "planar":
        bend = ca.dot(ca.cross(origin[1] - origin[0], tool_point - origin[1]), z0)
        return ca.vertcat(1.0, bend, 1.0)
    wc = origin[4] if family_name == "puma" else tool_point
    x1 = frames[1][:3, 0]
    arm = ca.dot(wc - origin[1], x1)
    side = ca.cross(ca.if_else(arm >= 0, 1.0, -1.0) * x1, z0)
    elbow = -ca.dot(ca.cross(origin[2] - origin[1], wc - origin[2]), side)
    wrist = ca.sin(p[5 * 4] + q[4]) if family_name == "puma" else ca.SX(1.0)
    return ca.vertcat(arm, elbow, wrist)
