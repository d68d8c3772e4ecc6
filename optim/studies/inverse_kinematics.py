"""``inverse_kinematics``: the joints a misaligned robot needs to reach given tool poses.

Plain data in and out (degrees, mm).  The real robot is the nominal one (a preset or links)
plus the given misalignments; the targets are world tool poses, or the poses the *nominal*
robot reaches at given joints (what a controller that ignores the misalignments aims at:
the answer is then the corrected command).  The solver is
:func:`optim.kinematics.inverse.inverse_kinematics`: the ideal robot's closed form in the
requested arm / elbow / wrist configuration (seed 001 section 3.2), refined by damped
Newton; each target answers with a status, and joints only when it was met.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics.inverse import FLAGS, inverse_kinematics
from caldoe.optim.studies.robot_input import joint_units, joints_of, misalignment_vector, robot_from

NAME = "inverse_kinematics"
TITLE = "Inverse kinematics of a misaligned robot"
REFERENCE = "Kermack 1986, section III.A; Rajagopalan 1986, section 3.2"
_ARCSEC = math.pi / 180.0 / 3600.0
#: API words of each flag for +1 and -1.
WORDS = {"arm": ("right", "left"), "elbow": ("up", "down"), "wrist": ("positive", "negative")}


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    nominal = robot_from(request.get("robot"), request.get("link_length_mm"))
    dp = misalignment_vector(nominal, dict(request.get("misalignments") or {}), "misalignments")
    real = nominal.with_parameters(nominal.nominal_parameters + dp, name=nominal.name)
    units = joint_units(nominal)
    targets = _targets(request, nominal)
    config = dict(request.get("configuration") or {})
    flags = {}
    for key in FLAGS:
        word = config.get(key, WORDS[key][0])
        if word not in WORDS[key]:
            raise InvalidInput(f"configuration.{key}", f"must be one of {list(WORDS[key])}")
        flags[key] = 1 if word == WORDS[key][0] else -1
    limits = request.get("joint_limits")
    if limits is not None:
        limits = np.asarray(limits, dtype=float)
        if limits.shape != (nominal.dof, 2):
            raise InvalidInput("joint_limits", f"needs {nominal.dof} pairs [low, high]")
        limits = limits * units[:, None]
    initial = request.get("initial_joints")
    ik = inverse_kinematics(
        real,
        targets,
        **flags,
        initial=None if initial is None else joints_of(nominal, initial, "initial_joints"),
        limits=limits,
    )
    solutions = [
        {
            "status": status,
            "joints": [float(x) for x in ik.joints[i] / units] if ik.found[i] else None,
            "position_error_mm": float(ik.position_error[i]),
            "orientation_error_arcsec": float(ik.orientation_error[i] / _ARCSEC),
            "iterations": int(ik.iterations[i]),
            "conditioning": float(ik.condition[i]),
        }
        for i, status in enumerate(ik.status)
    ]
    return {
        "study": NAME,
        "robot": nominal.name if isinstance(request.get("robot"), str) else "custom",
        "full_pose": real.dof >= 6,
        # enforced only where a closed-form family defines the flags
        "configuration": {k: WORDS[k][0 if v > 0 else 1] for k, v in flags.items()}
        if ik.family is not None
        else None,
        "seeded_by": ik.seeded_by,
        "solutions": solutions,
        "counts": {s: ik.status.count(s) for s in sorted(set(ik.status))},
    }


def _targets(request: Mapping[str, Any], nominal) -> np.ndarray:
    given, at_joints = request.get("targets"), request.get("target_joints")
    if (given is None) == (at_joints is None):
        raise InvalidInput("targets", "give either targets or target_joints, not both")
    if at_joints is not None:
        qs = np.array(
            [joints_of(nominal, q, f"target_joints.{i}") for i, q in enumerate(at_joints)]
        ).reshape(len(at_joints), nominal.dof)
        bad = np.flatnonzero(~np.isfinite(qs).all(axis=1))
        if bad.size:  # the first one named
            raise InvalidInput(f"target_joints.{bad[0]}", "must be finite numbers")
        return nominal.fk_transforms(qs)
    full = nominal.dof >= 6
    out = np.tile(np.eye(4), (len(given), 1, 1))
    for i, t in enumerate(given):
        out[i, :3, 3] = np.asarray(t.get("position"), dtype=float)
        rot = t.get("rotation")
        if full and rot is None:
            raise InvalidInput(f"targets.{i}.rotation", "a robot of six or more joints needs it")
        if not full and rot is not None:
            raise InvalidInput(
                f"targets.{i}.rotation",
                "a robot of fewer than six joints is solved for the tool point; leave it out",
            )
        if rot is not None:
            try:
                r = np.asarray(rot, dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidInput(f"targets.{i}.rotation", "must be a 3x3 matrix") from exc
            if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-6):
                raise InvalidInput(f"targets.{i}.rotation", "must be an orthonormal 3x3 matrix")
            out[i, :3, :3] = r
    return out
