"""Robots as requests give them: presets or links, misalignments, joints (degrees, mm)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics.presets import preset
from caldoe.optim.robot import CONVENTION_TEXT, CONVENTIONS, Link, Robot

_DEG = math.pi / 180.0
_ANGLES = ("theta", "alpha", "gamma")
_CONVENTION_RULE = (
    "is required, one of "
    + "; ".join(f"'{k}' ({v})" for k, v in CONVENTION_TEXT.items())
    + ". 'modified' is not accepted: it means Craig's convention to most readers and "
    "seed 003's skew link to others; write 'craig' or 'skew'"
)


def robot_from(spec: Any, link_length_mm: float | None) -> Robot:
    """A preset name or ``{"links": [...], "base", "tool"}`` (degrees and mm)."""
    if isinstance(spec, str):
        return preset(spec, 1000.0 if link_length_mm is None else link_length_mm)
    if not isinstance(spec, Mapping) or "links" not in spec:
        raise InvalidInput("robot", "must be a preset name or an object with 'links'")
    links = []
    for i, ln in enumerate(spec["links"]):
        convention = ln.get("convention")
        if convention not in CONVENTIONS:
            raise InvalidInput(f"robot.links.{i}.convention", _CONVENTION_RULE)
        if convention != "skew" and float(ln.get("gamma", 0.0)) != 0.0:
            raise InvalidInput(
                f"robot.links.{i}.gamma",
                f"only a 'skew' link has a nominal skew; a '{convention}' link has none "
                "(give the skew as a misalignment, or write the link as 'skew')",
            )
        try:
            links.append(
                Link(
                    type=ln.get("type", "revolute"),
                    convention=convention,
                    theta=float(ln.get("theta", 0.0)) * _DEG,
                    d=float(ln.get("d", 0.0)),
                    a=float(ln.get("a", 0.0)),
                    alpha=float(ln.get("alpha", 0.0)) * _DEG,
                    gamma=float(ln.get("gamma", 0.0)) * _DEG,
                )
            )
        except InvalidInput as exc:
            raise InvalidInput(
                exc.field.replace("robot.links", f"robot.links.{i}"), exc.rule
            ) from exc
    extra = {
        k: np.asarray(spec[k], dtype=float) for k in ("base", "tool") if spec.get(k) is not None
    }
    return Robot(tuple(links), name="custom", **extra)


def joint_units(robot: Robot) -> np.ndarray:
    """API units of each joint in internal ones: degrees for revolute, mm for prismatic."""
    return np.array([_DEG if ln.type == "revolute" else 1.0 for ln in robot.links])


def misalignment_vector(robot: Robot, given: Mapping[str, float], field: str) -> np.ndarray:
    """Parameter errors by name (``theta2``: degrees; ``a2``: mm) as the internal vector."""
    names = robot.parameter_names()
    dp = np.zeros(len(names))
    for key, value in given.items():
        if key not in names:
            raise InvalidInput(f"{field}.{key}", f"unknown parameter; this robot has {names}")
        kind = key.rstrip("0123456789")
        dp[names.index(key)] = float(value) * (_DEG if kind in _ANGLES else 1.0)
    return dp


def required_misalignments(robot: Robot, request: Mapping[str, Any], example: str) -> np.ndarray:
    """The request's ``misalignments`` (at least one) as the internal vector; ``example``
    shows one in the refusal, e.g. ``"{'theta2': 0.01}"``."""
    given = dict(request.get("misalignments") or {})
    if not given:
        raise InvalidInput(
            "misalignments",
            f"give at least one, e.g. {example}; names: {robot.parameter_names()}",
        )
    return misalignment_vector(robot, given, "misalignments")


def joints_of(robot: Robot, values: Any, field: str = "joints") -> np.ndarray:
    """One pose in API units as internal joint values."""
    q = np.asarray(values if values is not None else (), dtype=float).ravel()
    if q.size != robot.dof:
        raise InvalidInput(field, f"the robot has {robot.dof} joints; got {q.size}")
    return q * joint_units(robot)
