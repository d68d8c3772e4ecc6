"""What a controller or a robot library reads of a calibration: the DH table (CSV, JSON with
the covariance) and a URDF.

The URDF follows the ROS convention: each joint's ``<origin>`` is the fixed transform from
the previous joint's frame to this joint's, and the joint turns (or slides) about its own
z axis.  A link ``A_j(q) = Pre_j Rot(z, q) Post_j`` (standard DH and the skew link:
``Pre = Rot(z, theta)``, ``Post = Trans(z, d) Trans(x, a) Rot(x, alpha) Rot(y, beta)``;
Craig's: ``Pre = Rot(x, alpha) Trans(x, a) Rot(z, theta)``, ``Post = Trans(z, d) Rot(y,
beta)``) gives joint ``j`` the origin ``Post_{j-1} Pre_j``; the base transform is a fixed
joint from ``world`` and each SMR a fixed joint from the last link.  Lengths are metres and
angles radians, as URDF has them.  The joint-side terms (compliance, transmission errors)
depend on the pose and have no place in a URDF: the controller applies them to the joint
commands, from the DH table's JSON.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from caldoe.optim.robotcal.model import BASE_PARAMETERS, LINK_PARAMETERS, ArmModel


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def base_transform(model: ArmModel, p: np.ndarray) -> np.ndarray:
    """``E(b) B0`` (module :mod:`.model`), mm."""
    bx, by, bz, rx, ry, rz = (p[model.index[n]] for n in BASE_PARAMETERS)
    return _trans(bx, by, bz) @ _rot("z", rz) @ _rot("y", ry) @ _rot("x", rx) @ model.base


def split_link(convention: str, theta: float, d: float, a: float, alpha: float, beta: float):
    """``(Pre, Post)`` of a link (module docstring)."""
    if convention == "craig":
        return _rot("x", alpha) @ _trans(x=a) @ _rot("z", theta), _trans(z=d) @ _rot("y", beta)
    return _rot("z", theta), _trans(z=d) @ _trans(x=a) @ _rot("x", alpha) @ _rot("y", beta)


def tool_offset(model: ArmModel, p: np.ndarray, target: str) -> np.ndarray:
    single = len(model.tools) == 1
    return np.array(
        [p[model.index[f"tool_{a}" if single else f"tool_{a}[{target}]"]] for a in "xyz"]
    )


def rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw of a rotation ``R = Rot(z, y) Rot(y, p) Rot(x, r)``."""
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: roll folded into yaw
        return 0.0, pitch, math.atan2(-r[0, 1], r[1, 1])
    return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])


def _origin(t: np.ndarray) -> str:
    xyz = " ".join(repr(float(v) / 1000.0) for v in t[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{" ".join(repr(v) for v in rpy(t[:3, :3]))}"/>'


def urdf(model: ArmModel, p: np.ndarray, name: str | None = None) -> str:
    """The calibrated arm as URDF text (module docstring)."""
    robot = name or model.name
    out = [
        '<?xml version="1.0"?>',
        "<!-- written by caldoe: the calibrated geometry; the joint-side terms (compliance,",
        "     transmission errors) are in the parameter table's JSON -->",
        f'<robot name="{robot}">',
        '  <link name="world"/>',
        '  <link name="base_link"/>',
        '  <joint name="base" type="fixed"><parent link="world"/><child link="base_link"/>',
        f"    {_origin(base_transform(model, p))}</joint>",
    ]
    post = np.eye(4)
    parent = "base_link"
    for j, link in enumerate(model.links):
        vals = [p[model.index[f"{n}{j + 1}"]] for n in LINK_PARAMETERS]
        pre, nxt = split_link(link.convention, *vals)
        kind = "revolute" if link.type == "revolute" else "prismatic"
        limit = "6.283185307179586" if kind == "revolute" else "10.0"
        child = f"link{j + 1}"
        out += [
            f'  <link name="{child}"/>',
            f'  <joint name="joint{j + 1}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/>',
            f'    {_origin(post @ pre)}<axis xyz="0 0 1"/>',
            f'    <limit lower="-{limit}" upper="{limit}" effort="0" velocity="0"/></joint>',
        ]
        post, parent = nxt, child
    for target in model.tools:
        frame = "tool" if len(model.tools) == 1 else f"tool_{target}"
        t = post @ _trans(*tool_offset(model, p, target))
        out += [
            f'  <link name="{frame}"/>',
            f'  <joint name="{frame}_fixed" type="fixed"><parent link="{parent}"/>'
            f'<child link="{frame}"/>',
            f"    {_origin(t)}</joint>",
        ]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def dh_rows(model: ArmModel, p: np.ndarray, std: dict[str, float]) -> list[dict[str, Any]]:
    """One row per joint: convention and calibrated ``theta, d, a, alpha, beta`` (deg, mm),
    each with its standard deviation (``None`` where not identified)."""
    rows = []
    for j, link in enumerate(model.links):
        row: dict[str, Any] = {"joint": j + 1, "type": link.type, "convention": link.convention}
        for n in LINK_PARAMETERS:
            par = model.parameters[model.index[f"{n}{j + 1}"]]
            unit = "mm" if par.kind == "length" else "deg"
            row[f"{n}_{unit}"] = float(p[model.index[par.name]] * par.to_api)
            s = std.get(par.name)
            row[f"{n}_std_{unit}"] = None if s is None else float(s * par.to_api)
        rows.append(row)
    return rows


def dh_csv(rows: list[dict[str, Any]]) -> str:
    """The DH rows as CSV (an empty cell: the parameter was not identified)."""
    head = list(rows[0])
    lines = [",".join(head)]
    for r in rows:
        lines.append(
            ",".join(
                "" if r[h] is None else (f"{r[h]:.10g}" if isinstance(r[h], float) else str(r[h]))
                for h in head
            )
        )
    return "\n".join(lines) + "\n"
