"""``positioning_accuracy``: the hand's error ellipsoids for a robot pose (seed 002).

A plain-data entry point (API units in and out: degrees, mm), so any front end can serve
it without knowing the kinematics: :func:`run` takes the request as a mapping and returns
the answer as a mapping.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics.accuracy import positioning_accuracy
from caldoe.optim.propagation.regions import Ellipsoid
from caldoe.optim.studies.robot_input import joint_units, robot_from

NAME = "positioning_accuracy"
TITLE = "Positioning accuracy of the hand from the joints' errors"
REFERENCE = "Kotulski & Szczepanski 1992, sections 2 and 3"
_DEG = math.pi / 180.0


def _ellipsoid(e: Ellipsoid, plane: np.ndarray) -> dict[str, Any]:
    return {
        "radii": [float(r) for r in e.radii],
        "axes": [[float(x) for x in row @ plane] for row in e.axes],
        "probability": e.probability,
        "quantile": e.quantile,
        "kappa": e.kappa,
        "method": e.method,
    }


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    """Answer a positioning-accuracy request given as plain data."""
    robot = robot_from(request.get("robot"), request.get("link_length_mm"))
    units = joint_units(robot)
    joints = np.asarray(request.get("joints", ()), dtype=float)
    std = np.asarray(request.get("joint_std", ()), dtype=float)
    if joints.size != robot.dof:
        raise InvalidInput("joints", f"the robot has {robot.dof} joints; got {joints.size}")
    if std.size != robot.dof:
        raise InvalidInput("joint_std", f"the robot has {robot.dof} joints; got {std.size}")
    mc = request.get("monte_carlo")
    acc = positioning_accuracy(
        robot,
        joints * units,
        std * units,
        float(request.get("probability", 0.95)),
        chi2_quantile=request.get("chi2_quantile"),
        kappa=request.get("kappa"),
        monte_carlo=None if not mc else (int(mc["samples"]), int(mc["seed"])),
    )
    names = (
        ["x", "y", "z"]
        if acc.plane.shape[0] == 3
        else ["xyz"[int(np.argmax(np.abs(r)))] for r in acc.plane]
    )
    out: dict[str, Any] = {
        "study": NAME,
        "robot": robot.name if isinstance(request.get("robot"), str) else "custom",
        "joints": [float(x) for x in joints],
        "position": [float(x) for x in acc.position],
        "covariance": {
            "names": names,
            "matrix": [[float(x) for x in row] for row in acc.covariance],
        },
        "ellipsoid": _ellipsoid(acc.ellipsoid, acc.plane),
        "zonotope_ellipsoid": _ellipsoid(acc.zonotope, acc.plane),
        "monte_carlo": None,
    }
    if acc.monte_carlo is not None:
        m = acc.monte_carlo
        out["monte_carlo"] = {
            "samples": m.samples,
            "seed": m.seed,
            "mean_offset": [float(x) for x in m.mean_offset],
            "covariance": [[float(x) for x in row] for row in m.covariance],
            "std_ratio": [float(x) for x in m.std_ratio],
            "coverage": m.coverage,
        }
    return out
