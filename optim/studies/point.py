"""Triangulation of a target P = (X, Y, Z) in R_f (thesis 4.3.1 eq. 4.3.1, A.2, B.3).

The measurement model is the theodolite pair's (:mod:`optim.instruments.theodolite_pair`):
A reads the azimuth ``alpha'`` and the elevation ``phi``, B the azimuth ``beta'``, and the
point follows in closed form (A.2.1-A.2.3).  The baseline ``L`` and the offsets
``gamma1``, ``gamma2`` are carried in with their covariance, from a pre-calibration or
given directly.

Appendix B's measure (``thesis_intermediate``, B.3.3): the intermediates are the
baseline L, gamma1, gamma2 with their pre-calibration's own worst cases, and the three
readings; Y's bound is taken through X's, and Z's through X's and Y's, as B.3.3 nests
them (:mod:`optim.propagation.intermediate`).
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca

from caldoe.optim.instruments.theodolite_pair import OBSERVATIONS as PAIR_OBSERVATIONS
from caldoe.optim.instruments.theodolite_pair import sight_readings, triangulate
from caldoe.optim.studies.base import (
    LabParameter,
    ObservationSpec,
    Options,
    Quantity,
    Rule,
    SetupVariable,
    Study,
)

SETUP = (
    SetupVariable("X", "mm", "Target coordinate along AB (R_f)", 800.0, (-1000.0, 4000.0)),
    SetupVariable("Y", "mm", "Target coordinate in front of AB (R_f)", 1500.0, (100.0, 4000.0)),
    SetupVariable(
        "Z", "mm", "Target height above A's horizontal plane (R_f)", 300.0, (-1500.0, 1500.0)
    ),
)

ESTIMATES = (
    Quantity("X", "mm", "Triangulated X of the target (eq. A.2.1)"),
    Quantity("Y", "mm", "Triangulated Y of the target (eq. A.2.2)"),
    Quantity("Z", "mm", "Triangulated Z of the target (eq. A.2.3)"),
)

INPUTS = (
    Quantity("L", "mm", "Distance between the theodolites"),
    Quantity("gamma1", "deg", "Azimuth offset of theodolite A"),
    Quantity("gamma2", "deg", "Azimuth offset of theodolite B"),
)

OBSERVATIONS = PAIR_OBSERVATIONS

LAB = (
    LabParameter(
        "min_focus_distance_mm",
        "mm",
        "Minimum focusing distance: the target's "
        "distance from each theodolite must be at least this",
        1400.0,
    ),
    LabParameter(
        "min_intersection_angle_deg",
        "deg",
        "Smallest admissible angle APB between the two lines of sight",
        10.0,
    ),
)


def sight_rules(p: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], tag: str = "") -> list[Rule]:
    """Focusing distance and intersection angle at ``p`` (lab rules ``>= 0``)."""
    rules = _lab(p, b, lab, ())
    return [
        Rule(f"{r.name}{tag}", r.field, f"{r.text}{tag and ' at ' + tag.strip('_')}", r.expr)
        for r in rules
    ]


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    return OBSERVATIONS


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return sight_readings(u, b)


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return s


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(s, b, opts)


def _closed_form(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return triangulate(m, b)


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    X, Y = s[0], s[1]
    L = b[0]
    return [
        Rule("baseline_positive", "baseline.L", "L must be positive", L, 1.0),
        Rule(
            "in_front",
            "setup.Y",
            "the target must lie in front of the theodolite baseline "
            "(Y > 0), where the lines of sight intersect",
            Y,
            10.0,
        ),
        Rule(
            "off_axis_A",
            "setup",
            "the target must not coincide with theodolite A",
            X**2 + Y**2,
            1.0,
        ),
    ]


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    X, Y, Z = s[0], s[1], s[2]
    L = b[0]
    f = lab["min_focus_distance_mm"]
    angle = ca.pi - ca.atan2(Y, X) - ca.atan2(Y, L - X)
    return [
        Rule(
            "focus_A",
            "setup",
            "distance A-P >= min_focus_distance_mm",
            ca.sqrt(X**2 + Y**2 + Z**2) - f,
        ),
        Rule(
            "focus_B",
            "setup",
            "distance B-P >= min_focus_distance_mm",
            ca.sqrt((L - X) ** 2 + Y**2 + Z**2) - f,
        ),
        Rule(
            "intersection_angle",
            "setup",
            "angle APB >= min_intersection_angle_deg",
            (angle - lab["min_intersection_angle_deg"] * ca.pi / 180.0) * 1000.0,
        ),
    ]


POINT = Study(
    name="point",
    title="Triangulation of a target point from two azimuths and one elevation",
    reference="Rajagopalan 1986, eq. 4.3.1, A.2, B.3",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=INPUTS,
    unknowns=ESTIMATES,
    estimate_index=(0, 1, 2),
    region=("X", "Y", "Z"),
    lab_parameters=LAB,
    observations=_observations,
    readings=_readings,
    closed_form=_closed_form,
    truth=_truth,
    forward=_forward,
    domain=_domain,
    lab=_lab,
)
