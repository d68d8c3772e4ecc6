"""``misalignment``: what small link misalignments do to the tool (seed 003, IV.A).

Plain data in and out (degrees, mm).  At a pose: the error matrix E, the tool's position
error and its size, the tool's rotation angle and seed 003's out-of-plane angle xi
(Fig. IV.3), and each misalignment's own position error ranked (which one matters most
there).  On request, the same along a Cartesian straight line from the pose to
``path.end_joints`` with the shifted-cosine time history of seed 003 Fig. III.5-III.6
(the ideal robot's inverse kinematics gives the joints the controller commands; E says
how far the misaligned robot strays from the line), and the largest position error over
the joint space and where it occurs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics.errors import error_matrix
from caldoe.optim.kinematics.inverse import FLAGS, configuration_of
from caldoe.optim.kinematics.path import straight_line
from caldoe.optim.kinematics.worst import workspace_maximum
from caldoe.optim.studies.robot_input import (
    joint_units,
    joints_of,
    required_misalignments,
    robot_from,
)

NAME = "misalignment"
TITLE = "Tool errors caused by link misalignments (error matrix)"
REFERENCE = "Kermack 1986, section IV.A"
_DEG = math.pi / 180.0


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    robot = robot_from(request.get("robot"), request.get("link_length_mm"))
    names = robot.parameter_names()
    dp = required_misalignments(robot, request, "{'theta2': 0.01}")
    units = joint_units(robot)
    joints = joints_of(robot, request.get("joints")) / units
    err = error_matrix(robot, joints * units, dp)
    out: dict[str, Any] = {
        "study": NAME,
        "robot": robot.name if isinstance(request.get("robot"), str) else "custom",
        "joints": [float(x) for x in joints],
        "error_matrix": [[float(x) for x in row] for row in err.matrix],
        "position_error": [float(x) for x in err.position],
        "position_error_norm": err.position_norm,
        "rotation_error_deg": err.angle / _DEG,
        "xi_deg": _deg(err.xi),
        "shares": _shares(names, err.shares, dp),
        "path": None,
        "workspace_maximum": None,
    }
    if request.get("path"):
        out["path"] = _along_path(robot, joints * units, dp, request["path"], units, names)
    wm = request.get("workspace_maximum")
    if wm:
        lim = np.asarray(wm.get("joint_limits") or [[-180.0, 180.0]] * robot.dof, dtype=float)
        if lim.shape != (robot.dof, 2) or np.any(lim[:, 0] > lim[:, 1]):
            raise InvalidInput(
                "workspace_maximum.joint_limits",
                f"needs {robot.dof} pairs [low, high] with low <= high",
            )
        res = workspace_maximum(
            robot,
            dp,
            lim[:, 0] * units,
            lim[:, 1] * units,
            starts=int(wm.get("starts", 16)),
            seed=int(wm.get("seed", 0)),
        )
        out["workspace_maximum"] = {
            "position_error_norm": res.value,
            "joints": [float(x) for x in res.joints / units],
            "starts": res.starts,
            "converged": res.converged,
            "status": res.status,
        }
    return out


def _along_path(robot, start, dp, spec, units, names) -> dict[str, Any]:
    end = np.asarray(spec.get("end_joints", ()), dtype=float)
    if end.size != robot.dof:
        raise InvalidInput("path.end_joints", f"the robot has {robot.dof} joints; got {end.size}")
    path = straight_line(robot, start, end * units, int(spec.get("samples", 21)))
    samples, worst, per = [], None, np.zeros(len(names))
    for i, status in enumerate(path.ik.status):
        budget.check("the error matrix along the path", "path.samples")
        row: dict[str, Any] = {
            "time": float(path.time[i]),
            "s": float(path.s[i]),
            "status": status,
            "joints": None,
            "position_error_norm": None,
            "rotation_error_deg": None,
            "xi_deg": None,
        }
        if path.ik.found[i]:
            q = path.ik.joints[i]
            err = error_matrix(robot, q, dp)
            per = np.maximum(per, err.shares)
            row |= {
                "joints": [float(x) for x in q / units],
                "position_error_norm": err.position_norm,
                "rotation_error_deg": err.angle / _DEG,
                "xi_deg": _deg(err.xi),
            }
            if worst is None or err.position_norm > worst["position_error_norm"]:
                worst = {k: row[k] for k in ("time", "s", "joints", "position_error_norm")}
        samples.append(row)
    flags = path.configuration
    end_flags = configuration_of(robot, end * units)
    return {
        "configuration": None if flags is None else dict(zip(FLAGS, map(int, flags), strict=True)),
        "end_in_other_configuration": flags is not None and bool(np.any(flags != end_flags)),
        "samples": samples,
        "maximum": worst,
        "shares": _shares(names, per, dp),
        "unsolved": sum(not f for f in path.ik.found),
    }


def _deg(angle: float | None) -> float | None:
    return None if angle is None else angle / _DEG


def _shares(names: list[str], position_errors: np.ndarray, dp: np.ndarray) -> list[dict[str, Any]]:
    """Each given misalignment's position error, largest first."""
    ranked = sorted(
        ((names[i], float(position_errors[i])) for i in np.flatnonzero(dp)), key=lambda x: -x[1]
    )
    return [{"parameter": n, "position_error": v} for n, v in ranked]
