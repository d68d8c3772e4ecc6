"""The angle of a joint from two points on an extended tool (thesis 4.4, 5.4, B.7).

Two reference points ``A_1, A_2`` on a tool fixed to link j lie ``R_d`` apart on a line
across the joint axis, their midpoint at ``(X_t, Y_t, Z_t)`` in R_f.  With the axis along
``N``'s z (``axis``: along Z, X or Y of R_f), turning the joint to ``theta`` puts

    A_1,2 = t +- (R_d / 2) (cos theta x_N + sin theta y_N).

Both points are triangulated (eq. 4.3.1) and the joint angle is the direction of
``A_1 - A_2`` in the plane across the axis (eq. 4.4.1, whose printed form is the case of a
horizontal axis: ``tan^-1(dZ / sqrt(dX^2 + dY^2))``):

    theta_m = atan2(y_N . (A_1 - A_2), x_N . (A_1 - A_2)).

The least-squares estimator fits the rigid tool (angle, midpoint, R_d) to the six readings.
Thesis 5.4.1: the error falls as ``R_d`` grows (then flattens) and grows with ``Y``; its
optimum is 0.015 deg.

Appendix B's measure (``thesis_intermediate``, B.7.3): the intermediates are the two
tool points' X, Y, Z (B.3.3, with the baseline's own worst cases).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca

from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments.theodolite_pair import sight_readings, triangulate
from caldoe.optim.studies.base import (
    ObservationSpec,
    Options,
    Quantity,
    Rule,
    SetupVariable,
    Study,
)
from caldoe.optim.studies.joint_orientation import AXES, nominal_frame
from caldoe.optim.studies.point import INPUTS, sight_rules
from caldoe.optim.studies.point import LAB as SIGHT_LAB

#: The extended tool of 4.4: shared with the joint-stiffness study.
TOOL_SETUP = (
    SetupVariable("X_t", "mm", "Midpoint of A1 A2 along AB (R_f)", 800.0, (-1500.0, 3000.0)),
    SetupVariable("Y_t", "mm", "Midpoint of A1 A2 in front of AB (R_f)", 1600.0, (1400.0, 4000.0)),
    SetupVariable(
        "Z_t", "mm", "Midpoint height above A's horizontal plane", 0.0, (-1500.0, 1500.0)
    ),
    SetupVariable("R_d", "mm", "Distance A1 A2 on the extended tool", 600.0, (100.0, 1500.0)),
)
TOOL_UNKNOWNS = (
    Quantity("R_d", "mm", "Distance A1 A2"),
    Quantity("X_t", "mm", "Midpoint of A1 A2"),
    Quantity("Y_t", "mm", "Midpoint of A1 A2"),
    Quantity("Z_t", "mm", "Midpoint of A1 A2"),
)
SETUP = (
    *TOOL_SETUP,
    SetupVariable(
        "theta", "deg", "The joint angle (not chosen)", 30.0, (-180.0, 180.0), 100.0, False
    ),
)

ESTIMATES = (
    Quantity("theta", "deg", "Joint angle from A1 - A2 (eq. 4.4.1)"),
    Quantity("R_d", "mm", "Distance A1 A2 (a check of the tool)", weight=0.0),
)
UNKNOWNS = (Quantity("theta", "deg", "Joint angle"), *TOOL_UNKNOWNS)


def options_from_request(context: Mapping[str, Any]) -> Options:
    axis = str(context.get("axis", "z"))
    if axis not in AXES:
        raise InvalidInput("axis", f"must be one of {list(AXES)}")
    return (("axis", axis),)


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    return tuple(
        ObservationSpec(f"{k}_A{i}", "deg", kind, f"{what} of A{i}")
        for i in (1, 2)
        for k, kind, what in (
            ("alpha", "azimuth", "Azimuth at A"),
            ("beta", "azimuth", "Azimuth at B"),
            ("phi", "elevation", "Elevation at A"),
        )
    )


def points(u: ca.SX, opts: Options) -> tuple[ca.SX, ca.SX]:
    """A1 and A2 from (theta, R_d, X_t, Y_t, Z_t)."""
    n = nominal_frame(opts)
    half = 0.5 * u[1] * (ca.cos(u[0]) * n[:, 0] + ca.sin(u[0]) * n[:, 1])
    mid = u[2:5]
    return mid + half, mid - half


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return ca.vertcat(s[4], s[3], s[0], s[1], s[2])


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    a1, a2 = points(u, opts)
    return ca.vertcat(sight_readings(a1, b), sight_readings(a2, b))


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(_truth(s, b, opts), b, opts)


def tool_line(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    """``A_1 - A_2`` in the axis's frame, from the six readings of the two points."""
    return nominal_frame(opts).T @ (triangulate(m[0:3], b) - triangulate(m[3:6], b))


def _closed_form(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    d = tool_line(m, b, opts)
    return ca.vertcat(ca.atan2(d[1], d[0]), ca.norm_2(d))


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    a1, a2 = points(_truth(s, b, opts), opts)
    return [
        Rule("tool_length_positive", "setup.R_d", "A1 and A2 must be apart", s[3], 1.0),
        Rule("in_front_A1", "setup.Y_t", "A1 must lie in front of AB", a1[1], 10.0),
        Rule("in_front_A2", "setup.Y_t", "A2 must lie in front of AB", a2[1], 10.0),
    ]


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    a1, a2 = points(_truth(s, b, opts), opts)
    return sight_rules(a1, b, lab, "_A1") + sight_rules(a2, b, lab, "_A2")


JOINT_ANGLE = Study(
    name="joint_angle",
    title="Joint angle from two points on an extended tool",
    reference="Rajagopalan 1986, sections 4.4, 5.4, B.7",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=INPUTS,
    unknowns=UNKNOWNS,
    estimate_index=(0, 1),
    region=(),
    lab_parameters=SIGHT_LAB,
    observations=_observations,
    readings=_readings,
    closed_form=_closed_form,
    truth=_truth,
    forward=_forward,
    domain=_domain,
    lab=_lab,
    options_from=options_from_request,
    request_options=("axis",),
)
