"""Orientation of a joint axis from a point swept about it (thesis 4.3.1, 5.3.1, B.4).

A reference point on link j sits at radius ``R_p`` from the joint axis.  The joint is turned
to ``n`` positions ``phi_1..phi_n`` (the thesis uses four; three or more here), and the two
theodolites triangulate the point at each (eq. 4.3.1).  The joint frame is
``C = N Rot(z, theta_z) Rot(y, theta_y) Rot(x, theta_x)``, with ``N`` the nominal direction of
the axis in R_f (``axis``: along Z, as joint 1 of the PUMA at READY, or along X or Y), so the
point is

    P_i = c + R_p (cos phi_i x_C + sin phi_i y_C),    c = (X_c, Y_c, Z_c).

Estimators:

* ``closed_form`` — the thesis's difference formulas (4.3.2), derived from this geometry and
  generalised to any positions: ``P_i = c + A (cos phi_i, sin phi_i)`` is linear in ``c`` and
  ``A = R_p [x_C y_C]``, solved exactly by least squares over the positions (for the
  thesis's four at 90 deg steps this *is* the differences ``(P_2 - P_3) / 2`` and
  ``(P_4 - P_1) / 2`` of 4.3.2); then ``theta_z = atan2(A_y1, A_x1)``,
  ``theta_y = atan2(-A_z1, hypot(A_x1, A_y1))``, ``theta_x = asin(A_z2 / (|A_2| cos theta_y))``
  and ``R_p = |A_1|``;
* ``least_squares`` — the rigid circle (angles, centre, radius and the positions) fitted to
  every reading, weighted.

The positions are read from the joint's encoder (an observation with the instrument's
``encoder`` resolution).  The misalignment terms of 4.3.10-4.3.11 between two joints follow
from two such estimates: :func:`misalignment_terms`.

Appendix B's measure (``thesis_intermediate``, B.4): the intermediates are each swept
position's X, Y, Z (B.3.3, with the baseline's own worst cases) and the encoder readings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca

from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments.theodolite_pair import sight_readings, triangulate
from caldoe.optim.robot import rot
from caldoe.optim.studies.base import (
    ObservationSpec,
    Options,
    Quantity,
    Rule,
    SetupVariable,
    Study,
)
from caldoe.optim.studies.point import INPUTS, sight_rules
from caldoe.optim.studies.point import LAB as SIGHT_LAB

MAX_POSITIONS = 6
AXES = ("z", "x", "y")
_DEFAULT_PHI = (0.0, 90.0, 180.0, 270.0, 45.0, 135.0)

SETUP = (
    SetupVariable(
        "R_p", "mm", "Radius of the reference point about the axis", 700.0, (100.0, 1200.0)
    ),
    SetupVariable("X_c", "mm", "Centre of the circle along AB (R_f)", -500.0, (-2000.0, 4000.0)),
    SetupVariable(
        "Y_c", "mm", "Centre of the circle in front of AB (R_f)", 2500.0, (500.0, 4000.0)
    ),
    SetupVariable(
        "Z_c", "mm", "Centre of the circle above A's horizontal plane", 0.0, (-1500.0, 1500.0)
    ),
    SetupVariable(
        "theta_x", "deg", "True tilt of the axis about X (not chosen)", 0.0, (-5.0, 5.0), 1.0, False
    ),
    SetupVariable(
        "theta_y", "deg", "True tilt of the axis about Y (not chosen)", 0.0, (-5.0, 5.0), 1.0, False
    ),
    SetupVariable(
        "theta_z",
        "deg",
        "Joint zero direction about the axis (not chosen)",
        0.0,
        (-180.0, 180.0),
        1.0,
        False,
    ),
    *(
        SetupVariable(
            f"phi_{i}",
            "deg",
            f"Joint position {i} (used when positions >= {i})",
            _DEFAULT_PHI[i - 1],
            (-360.0, 360.0),
            100.0,
        )
        for i in range(1, MAX_POSITIONS + 1)
    ),
)

ESTIMATES = (
    Quantity("theta_x", "deg", "Orientation of the axis: turn about X (4.3.2)"),
    Quantity("theta_y", "deg", "Orientation of the axis: turn about Y (4.3.2)"),
    Quantity("theta_z", "deg", "Orientation of the joint's zero direction about Z (4.3.2)"),
    Quantity("X_c", "mm", "Centre of the circle (A.3)", weight=0.0),
    Quantity("Y_c", "mm", "Centre of the circle (A.3)", weight=0.0),
    Quantity("Z_c", "mm", "Centre of the circle (A.3)", weight=0.0),
    Quantity("R_p", "mm", "Radius of the circle (A.3)", weight=0.0),
)


def _options(context: Mapping[str, Any]) -> Options:
    n = int(context.get("positions", 4))
    if not 3 <= n <= MAX_POSITIONS:
        raise InvalidInput("positions", f"must be between 3 and {MAX_POSITIONS}")
    axis = str(context.get("axis", "z"))
    if axis not in AXES:
        raise InvalidInput("axis", f"must be one of {list(AXES)}")
    return (("positions", n), ("axis", axis))


def _n(opts: Options) -> int:
    return int(dict(opts).get("positions", 4))


def nominal_frame(opts: Options) -> ca.DM:
    """``N``: the nominal axis direction (the joint frame's z) in R_f."""
    axis = dict(opts).get("axis", "z")
    if axis == "x":  # Rot(y, 90 deg): z -> x
        return ca.DM([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    if axis == "y":  # Rot(x, -90 deg): z -> y
        return ca.DM([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    return ca.DM.eye(3)


def _used(opts: Options) -> tuple[str, ...]:
    return ("R_p", "X_c", "Y_c", "Z_c", "theta_x", "theta_y", "theta_z") + tuple(
        f"phi_{i}" for i in range(1, _n(opts) + 1)
    )


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    obs: list[ObservationSpec] = []
    for i in range(1, _n(opts) + 1):
        obs += [
            ObservationSpec(f"alpha_P{i}", "deg", "azimuth", f"Azimuth of position {i} read at A"),
            ObservationSpec(f"beta_P{i}", "deg", "azimuth", f"Azimuth of position {i} read at B"),
            ObservationSpec(f"phi_P{i}", "deg", "elevation", f"Elevation of position {i} at A"),
            ObservationSpec(f"joint_P{i}", "deg", "encoder", f"Joint encoder at position {i}"),
        ]
    return tuple(obs)


def tilted_frame(nominal: ca.DM, tx: ca.SX, ty: ca.SX, tz: ca.SX) -> ca.SX:
    """``N Rot(z, tz) Rot(y, ty) Rot(x, tx)``: the frame of an axis tilted from ``N``."""
    return nominal @ rot("z", tz)[:3, :3] @ rot("y", ty)[:3, :3] @ rot("x", tx)[:3, :3]


def positions(u: ca.SX, opts: Options) -> list[ca.SX]:
    """The reference point at each position, from (theta_x, theta_y, theta_z, X_c, Y_c,
    Z_c, R_p, phi_1, ..., phi_n)."""
    frame = tilted_frame(nominal_frame(opts), u[0], u[1], u[2])
    centre, radius = u[3:6], u[6]
    return [
        centre + radius * (ca.cos(u[7 + i]) * frame[:, 0] + ca.sin(u[7 + i]) * frame[:, 1])
        for i in range(_n(opts))
    ]


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    # setup order: R_p, X_c, Y_c, Z_c, theta_x, theta_y, theta_z, phi_1..phi_6
    return ca.vertcat(s[4], s[5], s[6], s[1], s[2], s[3], s[0], s[7 : 7 + _n(opts)])


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    out = []
    for i, p in enumerate(positions(u, opts)):
        out += [sight_readings(p, b), u[7 + i]]
    return ca.vertcat(*out)


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(_truth(s, b, opts), b, opts)


def _closed_form(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    n = _n(opts)
    nominal_t = nominal_frame(opts).T
    rows, pts = [], []
    for i in range(n):
        p = triangulate(m[4 * i : 4 * i + 3], b)
        phi = m[4 * i + 3]
        rows.append(ca.horzcat(1, ca.cos(phi), ca.sin(phi)))
        pts.append((nominal_t @ p).T)
    w, pp = ca.vertcat(*rows), ca.vertcat(*pts)
    x = ca.solve(w.T @ w, w.T @ pp)  # rows: c^T, (R_p x_C)^T, (R_p y_C)^T in N's frame
    a1, a2 = x[1, :].T, x[2, :].T
    theta_z = ca.atan2(a1[1], a1[0])
    theta_y = ca.atan2(-a1[2], ca.sqrt(a1[0] ** 2 + a1[1] ** 2))
    theta_x = ca.asin(a2[2] / (ca.norm_2(a2) * ca.cos(theta_y)))
    centre = nominal_frame(opts) @ x[0, :].T
    return ca.vertcat(theta_x, theta_y, theta_z, centre, ca.norm_2(a1))


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    n = _n(opts)
    phis = [s[7 + i] for i in range(n)]
    w = ca.vertcat(*[ca.horzcat(1, ca.cos(p), ca.sin(p)) for p in phis])
    spread = ca.det(w.T @ w) / n**3  # 1/8 for evenly spread positions, 0 when degenerate
    rules = [
        Rule("radius_positive", "setup.R_p", "the reference point must be off the axis", s[0], 1.0),
        Rule(
            "positions_distinct",
            "setup",
            "the joint positions must not all coincide (at least three distinct)",
            spread,
            1e-4,
        ),
    ]
    u = _truth(s, b, opts)
    for i, p in enumerate(positions(u, opts)):
        rules.append(
            Rule(
                f"in_front_P{i + 1}",
                "setup.Y_c",
                f"position {i + 1} must lie in front of AB",
                p[1],
                10.0,
            )
        )
    return rules


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    rules: list[Rule] = []
    for i, p in enumerate(positions(_truth(s, b, opts), opts)):
        rules += sight_rules(p, b, lab, f"_P{i + 1}")
    return rules


JOINT_ORIENTATION = Study(
    name="joint_orientation",
    title="Orientation of a joint axis from a point swept about it",
    reference="Rajagopalan 1986, sections 4.3.1, 5.3.1, B.4",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=INPUTS,
    unknowns=ESTIMATES,
    unknowns_for=lambda opts: (
        *ESTIMATES,
        *(Quantity(f"phi_{i}", "deg", "Joint position") for i in range(1, _n(opts) + 1)),
    ),
    estimate_index=tuple(range(7)),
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
    used_setup_names=_used,
    request_options=("positions", "axis"),
)


def misalignment_terms(
    theta: tuple[float, float, float], theta_prev: tuple[float, float, float]
) -> dict[str, float]:
    """Thesis 4.3.10-4.3.11 from two joints' orientations (radians in, radians out):
    ``Delta alpha_j = Delta theta_xj`` and ``Delta theta_j = sqrt(Delta theta_yj^2 +
    Delta theta_zj^2)`` (the thesis's +- is the sign of ``Delta theta_zj``)."""
    d = [a - b for a, b in zip(theta, theta_prev, strict=True)]
    return {
        "delta_theta_x": d[0],
        "delta_theta_y": d[1],
        "delta_theta_z": d[2],
        "delta_alpha": d[0],
        "delta_theta": math.copysign(math.hypot(d[1], d[2]), d[2] if d[2] != 0 else 1.0),
    }
