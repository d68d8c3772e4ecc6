"""Joint centres, link lengths and offsets of the PUMA 560 (thesis 4.3.2, 5.3.2, A.3, B.5-B.6).

The robot stands in READY (joints 1, 4, 6 vertical; 2, 3, 5 horizontal; seed 001 Fig. 3.2)
with its base at ``(X_c1, Y_c1, Z_c1)`` in R_f.  Each joint j in turn moves a point of its
link, ``R_j`` from the axis, to three positions ``-sweep, 0, +sweep`` about READY with the
others locked (A.3); a target at the flange centre is sighted once.  Every position is
triangulated (eq. 4.3.1) and the joint's encoder is read.

Per joint, the circle through its three points gives the axis (its normal) and the joint
centre (A.3, B.5); the closed form needs no joint angles, so the encoder's error does not
enter it (least squares weighs the encoder readings in).  The link parameters follow
from the axes by their common normals (the circle point analysis; for the parallel axes
2 and 3, whose common normal is not unique, the plane across axis 2, as the skew
link of seed 003 II.C does):

* ``a1`` — the distance between the parallel axes 2 and 3 (the upper arm, 432.0 mm);
* ``d1`` — along axis 2, from the common normal of axes 1, 2 to that of axes 3, 4 (the
  shoulder offset, 149.1 mm);
* ``a2`` — the length of the common normal of axes 3 and 4 (20.3 mm; Fig. 5.10 gives it a
  sign from the chain's frames, the length has none);
* ``d2`` — along axis 4, between the common normals of axes 3, 4 and 4, 5 (432.0 mm);
* ``d3`` — along axis 6, from the common normal of axes 5, 6 to the flange target (57.1 mm).

These are the thesis's five (B.6), defined from the geometry so that they hold for a
misaligned robot too; the printed B.6 formulas (``d1 = Y_c6 - Y_c1``, ...) are their
READY-pose special cases.  Least squares fits the rigid circles (axis angles, centre,
radius, positions) to every reading of each joint; its link parameters are the same
functions of the fitted axes.  Injected misalignments (an option) make the robot the
thesis measured (Fig. 5.10).

Thesis 5.3.2 finds the errors flatten beyond R = 500 mm.  Here that holds with an accurate
baseline; with the thesis lab's pre-calibration errors the baseline's distortion of space
grows with the points' spread, and the errors rise again past R = 300-500 mm.

Appendix B's measure (``thesis_intermediate``, B.5-B.6): the intermediates are the
triangulated points' X, Y, Z (B.3.3) and the encoder readings; the thesis's further level,
the joint centres' own bounds (B.5), is not taken separately.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments.theodolite_pair import sight_readings, triangulate
from caldoe.optim.kinematics.presets import PUMA_READY, preset
from caldoe.optim.studies.base import ObservationSpec, Options, Quantity, Rule, SetupVariable, Study
from caldoe.optim.studies.joint_orientation import tilted_frame
from caldoe.optim.studies.point import INPUTS, sight_rules
from caldoe.optim.studies.point import LAB as SIGHT_LAB

JOINTS = 6
_DEG = math.pi / 180.0
_ANGLES = ("theta", "alpha", "gamma")

SETUP = (
    SetupVariable("X_c1", "mm", "Robot base along AB (R_f)", 800.0, (-1500.0, 3000.0)),
    SetupVariable("Y_c1", "mm", "Robot base in front of AB (R_f)", 2500.0, (1400.0, 4000.0)),
    SetupVariable("Z_c1", "mm", "Robot base below A's horizontal plane", -500.0, (-1500.0, 1500.0)),
    *(
        SetupVariable(
            f"R_{j}", "mm", f"Radius of joint {j}'s reference point", 600.0, (100.0, 1200.0)
        )
        for j in range(1, JOINTS + 1)
    ),
    SetupVariable(
        "sweep", "deg", "Each joint turns -sweep, 0, +sweep about READY", 60.0, (10.0, 120.0), 100.0
    ),
)
_LINKS = (
    Quantity("a1", "mm", "Upper arm: distance of the parallel axes 2 and 3 (thesis a1)"),
    Quantity("a2", "mm", "Common normal of axes 3 and 4 (thesis a2)"),
    Quantity("d1", "mm", "Shoulder offset along axis 2 (thesis d1)"),
    Quantity("d2", "mm", "Forearm along axis 4 (thesis d2)"),
    Quantity("d3", "mm", "Wrist to flange along axis 6 (thesis d3)"),
)
ESTIMATES = (
    *_LINKS,
    *(
        Quantity(f"{c}_c{j}", "mm", f"Joint {j} centre (A.3)", weight=0.0)
        for j in range(1, JOINTS + 1)
        for c in "XYZ"
    ),
)


def _options(context: Mapping[str, Any]) -> Options:
    given = dict(context.get("misalignments") or {})
    names = preset("puma560_thesis").parameter_names()
    out = []
    for key, value in sorted(given.items()):
        if key not in names:
            raise InvalidInput(f"misalignments.{key}", f"unknown parameter; the PUMA has {names}")
        if not math.isfinite(float(value)) or abs(float(value)) > 50.0:
            raise InvalidInput(f"misalignments.{key}", "must be a finite number within +-50")
        out.append((key, float(value)))
    return (("misalignments", tuple(out)),)


def _robot(opts: Options):  # noqa: ANN202 - a Robot
    puma = preset("puma560_thesis")
    p = puma.nominal_parameters.copy()
    names = puma.parameter_names()
    for key, value in dict(opts).get("misalignments", ()):
        p[names.index(key)] += value * (_DEG if key.rstrip("0123456789") in _ANGLES else 1.0)
    return puma.with_parameters(p)


def _ready_frames(opts: Options, base: ca.SX) -> list[ca.SX]:
    """World frames of the base and links 1..6 at READY, the base placed at ``base``."""
    robot = _robot(opts)
    q = ca.DM(np.array(PUMA_READY) * _DEG)
    t = ca.SX.eye(4)
    t[:3, 3] = base
    return [t @ f for f in robot.link_frames(q, ca.DM(robot.nominal_parameters))]


def _nominal_axes() -> list[np.ndarray]:
    """Orthonormal frames whose z is each joint's nominal axis at READY (for the LS angles)."""
    frames = _ready_frames((("misalignments", ()),), ca.DM.zeros(3))
    return [np.asarray(ca.evalf(frames[j][:3, :3])) for j in range(JOINTS)]


_NOMINAL = _nominal_axes()


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    obs: list[ObservationSpec] = []
    for j in range(1, JOINTS + 1):
        for k in range(1, 4):
            tag = f"J{j}P{k}"
            obs += [
                ObservationSpec(
                    f"alpha_{tag}", "deg", "azimuth", f"Azimuth at A, joint {j} pos. {k}"
                ),
                ObservationSpec(
                    f"beta_{tag}", "deg", "azimuth", f"Azimuth at B, joint {j} pos. {k}"
                ),
                ObservationSpec(
                    f"phi_{tag}", "deg", "elevation", f"Elevation at A, joint {j} pos. {k}"
                ),
                ObservationSpec(
                    f"joint_{tag}", "deg", "encoder", f"Encoder of joint {j}, pos. {k}"
                ),
            ]
    return (
        *obs,
        ObservationSpec("alpha_F", "deg", "azimuth", "Azimuth of the flange target at A"),
        ObservationSpec("beta_F", "deg", "azimuth", "Azimuth of the flange target at B"),
        ObservationSpec("phi_F", "deg", "elevation", "Elevation of the flange target at A"),
    )


def _circle_frame(j: int, u: ca.SX) -> ca.SX:
    """Joint j's circle frame from its unknowns (theta_x, theta_y, theta_z, ...)."""
    return tilted_frame(ca.DM(_NOMINAL[j]), u[0], u[1], u[2])


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    """Unknowns: per joint (theta_x, theta_y, theta_z, centre, R, phi_1..3), then the flange
    target, all from the READY frames of the (misaligned) robot."""
    frames = _ready_frames(opts, s[0:3])
    sweep = s[9]
    out = []
    for j in range(JOINTS):
        rel = ca.DM(_NOMINAL[j]).T @ frames[j][:3, :3]  # Rz(tz) Ry(ty) Rx(tx)
        ty = ca.asin(-rel[2, 0])
        tx = ca.atan2(rel[2, 1], rel[2, 2])
        tz = ca.atan2(rel[1, 0], rel[0, 0])
        out += [tx, ty, tz, frames[j][:3, 3], s[3 + j], -sweep, 0.0, sweep]
    out.append(frames[JOINTS][:3, 3])
    return ca.vertcat(*out)


def _points(u: ca.SX) -> tuple[list[list[ca.SX]], ca.SX]:
    pts = []
    for j in range(JOINTS):
        uj = u[10 * j : 10 * j + 10]
        f = _circle_frame(j, uj)
        pts.append(
            [
                uj[3:6] + uj[6] * (ca.cos(uj[7 + k]) * f[:, 0] + ca.sin(uj[7 + k]) * f[:, 1])
                for k in range(3)
            ]
        )
    return pts, u[10 * JOINTS : 10 * JOINTS + 3]


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    pts, flange = _points(u)
    out = []
    for j in range(JOINTS):
        for k in range(3):
            out += [sight_readings(pts[j][k], b), u[10 * j + 7 + k]]
    out.append(sight_readings(flange, b))
    return ca.vertcat(*out)


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(_truth(s, b, opts), b, opts)


def _feet(p1: ca.SX, u1: ca.SX, p2: ca.SX, u2: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The feet of the common normal of two non-parallel lines."""
    w = p1 - p2
    bb = ca.dot(u1, u2)
    den = 1 - bb**2
    t1 = (bb * ca.dot(u2, w) - ca.dot(u1, w)) / den
    t2 = (ca.dot(u2, w) - bb * ca.dot(u1, w)) / den
    return p1 + t1 * u1, p2 + t2 * u2


def link_quantities(centres: list[ca.SX], normals: list[ca.SX], flange: ca.SX) -> ca.SX:
    """The thesis's a1, a2, d1, d2, d3 from the joint axes (see the module docstring)."""
    c, n = centres, normals
    rel = c[2] - c[1]
    a1 = ca.norm_2(rel - ca.dot(rel, n[1]) * n[1])
    _, f12_on2 = _feet(c[0], n[0], c[1], n[1])
    f34_on3, f34_on4 = _feet(c[2], n[2], c[3], n[3])
    a2 = ca.norm_2(f34_on4 - f34_on3)
    d1 = ca.dot(f34_on3 - f12_on2, n[1])
    f45_on4, _ = _feet(c[3], n[3], c[4], n[4])
    d2 = ca.dot(f45_on4 - f34_on4, n[3])
    _, f56_on6 = _feet(c[4], n[4], c[5], n[5])
    d3 = ca.dot(flange - f56_on6, n[5])
    return ca.vertcat(a1, a2, d1, d2, d3)


def _estimates(centres: list[ca.SX], normals: list[ca.SX], flange: ca.SX) -> ca.SX:
    return ca.vertcat(link_quantities(centres, normals, flange), *centres)


def circumcircle(p1: ca.SX, p2: ca.SX, p3: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Centre and unit normal of the circle through three points (A.3: the three equations
    ``(X_c - X_pi)^2 + ... = R^2`` solved in the circle's plane).  The normal follows the
    points' order, so it is the joint's sense of rotation."""
    a, b = p1 - p3, p2 - p3
    axb = ca.cross(a, b)
    centre = p3 + ca.cross(ca.dot(a, a) * b - ca.dot(b, b) * a, axb) / (2 * ca.dot(axb, axb))
    normal = ca.cross(p2 - p1, p3 - p2)
    return centre, normal / ca.norm_2(normal)


def from_points(points: list[ca.SX]) -> ca.SX:
    """The estimates from the triangulated points: six joints' three (in the order of their
    positions), then the flange target.  The joint angles are not needed (A.3)."""
    centres, normals = [], []
    for j in range(JOINTS):
        c, n = circumcircle(*points[3 * j : 3 * j + 3])
        centres.append(c)
        normals.append(n)
    return _estimates(centres, normals, points[3 * JOINTS])


def _closed_form(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    idx = [12 * j + 4 * k for j in range(JOINTS) for k in range(3)] + [12 * JOINTS]
    return from_points([triangulate(m[i : i + 3], b) for i in idx])


def _from_unknowns(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    centres = [u[10 * j + 3 : 10 * j + 6] for j in range(JOINTS)]
    normals = [_circle_frame(j, u[10 * j : 10 * j + 10])[:, 2] for j in range(JOINTS)]
    return _estimates(centres, normals, u[10 * JOINTS : 10 * JOINTS + 3])


def _all_points(s: ca.SX, b: ca.SX, opts: Options) -> list[tuple[str, ca.SX]]:
    pts, flange = _points(_truth(s, b, opts))
    named = [(f"_J{j + 1}P{k + 1}", pts[j][k]) for j in range(JOINTS) for k in range(3)]
    return [*named, ("_F", flange)]


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    rules = [Rule("sweep_positive", "setup.sweep", "each joint must turn", s[9], 1e-3)]
    rules += [
        Rule(
            f"radius_{j}", f"setup.R_{j}", "the reference point must be off the axis", s[2 + j], 1.0
        )
        for j in range(1, JOINTS + 1)
    ]
    rules += [
        Rule(
            f"in_front{tag}",
            "setup.Y_c1",
            f"point {tag.strip('_')} must lie in front of AB",
            p[1],
            10.0,
        )
        for tag, p in _all_points(s, b, opts)
    ]
    return rules


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    rules: list[Rule] = []
    for tag, p in _all_points(s, b, opts):
        rules += sight_rules(p, b, lab, tag)
    return rules


UNKNOWNS = tuple(
    Quantity(f"{name}_{j}", unit, f"Joint {j}'s circle")
    for j in range(1, JOINTS + 1)
    for name, unit in (
        ("theta_x", "deg"),
        ("theta_y", "deg"),
        ("theta_z", "deg"),
        ("X_c", "mm"),
        ("Y_c", "mm"),
        ("Z_c", "mm"),
        ("R", "mm"),
        ("phi_1", "deg"),
        ("phi_2", "deg"),
        ("phi_3", "deg"),
    )
) + (
    Quantity("X_F", "mm", "Flange"),
    Quantity("Y_F", "mm", "Flange"),
    Quantity("Z_F", "mm", "Flange"),
)

LINK_PARAMETERS = Study(
    name="link_parameters",
    title="Joint centres, link lengths and offsets of the PUMA 560 in READY",
    reference="Rajagopalan 1986, sections 4.3.2, 5.3.2, A.3, B.5-B.6",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=INPUTS,
    unknowns=UNKNOWNS,
    estimate_index=(),
    region=(),
    lab_parameters=SIGHT_LAB,
    observations=_observations,
    readings=_readings,
    closed_form=_closed_form,
    truth=_truth,
    forward=_forward,
    domain=_domain,
    lab=_lab,
    options_from=_options,
    request_options=("misalignments",),
    estimates_from=_from_unknowns,
)
