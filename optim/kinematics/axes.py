"""Circle point analysis: joint axes from swept points, and the chain they imply.

Thesis 4.3.2 and A.3: turning one joint with the others locked moves a point of its link
on a circle about the joint axis; three or more positions give the circle's centre,
normal (the axis) and radius.  From the measured axes the link parameters follow:

* for consecutive axes that are not nearly parallel, the common normal gives the standard
  Denavit-Hartenberg ``d`` (along the earlier axis), ``a`` (its length), ``theta`` and
  ``alpha``;
* for nearly parallel axes, where that common normal runs off along the axes (its ``d``
  grows as 1 / angle), the skew link of seed 003 II.C keeps the frame on the
  physical link: ``d = 0``, the frame origin where the next axis meets the plane across the
  previous one, and the small skew ``gamma`` (``D = A Rot(y, gamma)``).

:func:`chain_from_axes` rebuilds a :class:`Robot` whose forward kinematics equals the
measured robot's at every pose (tested to 1e-9 mm), from the axes measured at one pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics.geometry import common_normal
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Link, Robot, link_transform


@dataclass(frozen=True)
class Circle:
    """A fitted circle: centre, unit normal (the axis), radius, and the unit direction from
    the centre to the point at joint angle zero."""

    centre: FloatArray
    normal: FloatArray
    radius: float
    zero_direction: FloatArray


def fit_circle(points: FloatArray, angles: Sequence[float]) -> Circle:
    """The circle through points at known joint angles (rad): ``P_i = c + A (cos, sin)``
    solved by linear least squares (exact for three or more distinct positions)."""
    p = np.asarray(points, dtype=float)
    phi = np.asarray(angles, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != phi.size or phi.size < 3:
        raise InvalidInput("points", "needs three or more (x, y, z) points with their angles")
    w = np.stack([np.ones_like(phi), np.cos(phi), np.sin(phi)], axis=1)
    sol, *_ = np.linalg.lstsq(w, p, rcond=None)
    if np.linalg.matrix_rank(w) < 3:
        raise InvalidInput("angles", "needs three distinct joint positions")
    centre, a1, a2 = sol
    normal = np.cross(a1, a2)
    return Circle(
        centre, normal / np.linalg.norm(normal), float(np.linalg.norm(a1)), a1 / np.linalg.norm(a1)
    )


def _unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v)


def _angle_about(axis: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """Angle from ``a`` to ``b`` about ``axis`` (both across it)."""
    return math.atan2(float(np.cross(a, b) @ axis), float(a @ b))


@dataclass(frozen=True)
class MeasuredChain:
    robot: Robot
    conventions: tuple[str, ...]  # per link: "dh" or "skew"
    angles_between_axes: FloatArray  # rad, between axis j and j + 1


def chain_from_axes(
    centres: FloatArray,
    directions: FloatArray,
    joints: Sequence[float],
    flange: FloatArray,
    *,
    base_x: FloatArray = (1.0, 0.0, 0.0),
    tool: FloatArray | None = None,
    parallel_deg: float = 1.0,
) -> MeasuredChain:
    """The revolute chain whose joint ``j`` turns about the line ``centres[j] +
    t directions[j]`` (world, measured at the joint values ``joints``), ending at the world
    ``flange`` frame (4x4: the last link's frame at that pose).

    The base frame sits at ``centres[0]`` with z along the first axis and x as near
    ``base_x`` as the axis allows.  Consecutive axes within ``parallel_deg`` of parallel
    get a skew link (seed 003 II.C: ``d = 0`` and a skew); the others standard ones.  ``tool`` (4x4,
    default identity) is appended after the flange.
    """
    c = np.asarray(centres, dtype=float)
    u = np.array([_unit(np.asarray(x, dtype=float)) for x in directions])
    n = c.shape[0]
    if c.shape != (n, 3) or u.shape != (n, 3) or len(joints) != n or n < 1:
        raise InvalidInput("axes", "needs one centre, direction and joint value per joint")
    z = u[0]
    hint = np.asarray(base_x, dtype=float)
    x = hint - (hint @ z) * z
    if np.linalg.norm(x) < 1e-9:
        raise InvalidInput("base_x", "must not lie along the first axis")
    x = _unit(x)
    frame = np.eye(4)
    frame[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    frame[:3, 3] = c[0]
    base = frame.copy()
    links, conventions, between = [], [], []
    tol = math.radians(parallel_deg)
    for j in range(n):
        o, xj, zj = frame[:3, 3], frame[:3, 0], frame[:3, 2]
        if j < n - 1:
            p, v = c[j + 1], u[j + 1]  # its sense is the joint's: keep it
            angle = math.acos(min(1.0, abs(float(zj @ v))))
            between.append(angle)
            if angle > tol:  # standard DH: the common normal
                cn = common_normal(o, zj, p, v)
                d, a = cn.t1, cn.length
                xn = (cn.foot2 - cn.foot1) / a if a > 1e-9 else _unit(np.cross(zj, v))
                conventions.append("dh")
            else:  # skew link: stay in the plane across the previous axis
                s = float((o - p) @ zj) / float(v @ zj)
                onext = p + s * v
                d, a = 0.0, float(np.linalg.norm(onext - o))
                xn = (onext - o) / a if a > 1e-9 else xj
                conventions.append("skew")
            theta = _angle_about(zj, xj, xn)
            yn = np.cross(zj, xn)
            vx, vy, vz = float(v @ xn), float(v @ yn), float(v @ zj)
            gamma = math.asin(max(-1.0, min(1.0, vx))) if conventions[-1] == "skew" else 0.0
            alpha = math.atan2(-vy, vz)
        else:  # the last link: onto the flange frame (no skew assumed)
            fl = np.asarray(flange, dtype=float)
            rel = fl[:3, 3] - o
            d = float(rel @ zj)
            inplane = rel - d * zj
            a = float(np.linalg.norm(inplane))
            target_x = fl[:3, 0] - float(fl[:3, 0] @ zj) * zj
            xn = inplane / a if a > 1e-9 else _unit(target_x)
            theta = _angle_about(zj, xj, xn)
            alpha, gamma = 0.0, 0.0
            conventions.append("dh")
        links.append(
            Link(
                convention=conventions[-1],
                theta=theta - float(joints[j]),
                d=d,
                a=a,
                alpha=alpha,
                gamma=gamma,
            )
        )
        frame = frame @ np.asarray(ca.evalf(link_transform(theta, d, a, alpha, gamma)))
    tool_m = np.eye(4) if tool is None else np.asarray(tool, dtype=float)
    last_to_flange = np.linalg.inv(frame) @ np.asarray(flange, dtype=float)
    return MeasuredChain(
        Robot(tuple(links), base=base, tool=last_to_flange @ tool_m, name="measured"),
        tuple(conventions),
        np.array(between),
    )
