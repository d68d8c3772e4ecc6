"""A Cartesian straight-line path with the thesis's shifted-cosine time history.

Seed 003 Fig. III.5-III.6: the tool moves on a straight line between two end points; the
non-dimensional path parameter ``s`` (0 to 1, the fraction of the line covered) follows the
non-dimensional time ``t`` as ``s = (1 - cos(pi t)) / 2``.  Robots of six or more joints
also turn their tool from the start orientation to the end one, by the same ``s`` along the
shortest rotation (spherical linear interpolation).  The joints at each sample come from
:func:`optim.kinematics.inverse.inverse_kinematics` in the start pose's configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput, TimeLimitReached
from caldoe.optim.kinematics.inverse import (
    InverseKinematics,
    configuration_of,
    inverse_kinematics,
    joined,
)
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Robot


def shifted_cosine(t: FloatArray) -> FloatArray:
    """Seed 003 Fig. III.6: ``s(t) = (1 - cos(pi t)) / 2`` for ``0 <= t <= 1``."""
    return 0.5 * (1.0 - np.cos(math.pi * np.asarray(t, dtype=float)))


@dataclass(frozen=True)
class Path:
    time: FloatArray  # (N,) non-dimensional
    s: FloatArray  # (N,) fraction of the line
    targets: FloatArray  # (N, 4, 4) world tool poses
    ik: InverseKinematics  # joints and a status per sample
    configuration: FloatArray | None  # the start's (arm, elbow, wrist), kept along the line


def straight_line(robot: Robot, start: FloatArray, end: FloatArray, samples: int = 21) -> Path:
    """The path from the tool pose at joints ``start`` to the one at ``end`` (rad or mm)."""
    if not 2 <= samples <= 10_001:
        raise InvalidInput("path.samples", "must be between 2 and 10001")
    t0, t1 = robot.fk(start), robot.fk(end)
    time = np.linspace(0.0, 1.0, samples)
    s = shifted_cosine(time)
    targets = np.tile(np.eye(4), (samples, 1, 1))
    targets[:, :3, 3] = t0[:3, 3] + s[:, None] * (t1[:3, 3] - t0[:3, 3])
    if robot.dof >= 6:
        # R(s) = R0 exp(s log(R0^T R1)): R0^T R1 is a proper rotation even when the tool
        # frame is left-handed (the thesis's tool E reverses all three axes).
        rel = Rotation.from_matrix(t0[:3, :3].T @ t1[:3, :3])
        turn = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), rel]))
        targets[:, :3, :3] = t0[:3, :3] @ turn(s).as_matrix()
    else:
        targets[:, :3, :3] = t0[:3, :3]
    flags = configuration_of(robot, np.asarray(start, dtype=float))
    if flags is not None:
        try:
            ik = inverse_kinematics(robot, targets, arm=flags[0], elbow=flags[1], wrist=flags[2])
        except TimeLimitReached as stop:  # the samples set the work, not a targets field
            raise TimeLimitReached(stop.where, "path.samples") from None
    else:
        ik = _continued(robot, targets, np.asarray(start, dtype=float))
    return Path(time, s, targets, ik, flags)


def _continued(robot: Robot, targets: FloatArray, start: FloatArray) -> InverseKinematics:
    """No closed form: each sample starts from the previous sample's joints."""
    parts, q = [], start
    for target in targets:
        budget.check("the path's inverse kinematics", "path.samples")
        one = inverse_kinematics(robot, target if robot.dof >= 6 else target[:3, 3], initial=q)
        parts.append(one)
        if one.found[0]:
            q = one.joints[0]
    return joined(parts, "the previous sample's joints")
