"""Pre-calibration of the theodolite pair: L, gamma1, gamma2 (thesis 4.2, 5.2, A.1, B.1-B.2).

Geometry (DESIGN.md, study 1).  In the ruler's frame, x along the ruler from C to E and y
from the theodolites towards the ruler, with theodolite A at the origin::

    C = (-X1, Y1),   D = (r1 - X1, Y1),   E = (R - X1, Y1),
    B = (sqrt(L^2 - (Y1 - Y2)^2), Y1 - Y2)

so Y1 and Y2 are the perpendicular distances of A and B from the ruler line.  R_f has its
X axis along AB and its Y axis towards the ruler.

Reading conventions (the same as the triangulation of A.2): theodolite A reads
``alpha' = gamma1 + a``, with ``a`` the counter-clockwise angle from AB to the target;
theodolite B reads ``beta' = gamma2 + b``, with ``b`` the clockwise angle from BA to the
target (mirror images of each other, both positive for targets in front of AB).

Closed form (4.2.1-4.2.5, derived from this geometry; the printed subscripts are garbled):
``alpha1 = alpha'_C - alpha'_D`` (angle CAD), ``alpha2 = alpha'_D - alpha'_E`` (DAE),
``beta1 = beta'_D - beta'_C`` (CBD), ``beta2 = beta'_E - beta'_D`` (DBE);
``theta1`` = angle ACE from ``tan theta1 = sin(a1 + a2) / (r1 sin a2 / (r2 sin a1) -
cos(a1 + a2))``, ``phi1 = pi - a1 - a2 - theta1``, ``AC = R sin phi1 / sin(a1 + a2)``
(and the same at B); then with C at the origin ``A = AC (cos theta1, -sin theta1)``,
``B = BC (cos theta2, -sin theta2)``, ``L = |AB|`` (4.2.1); ``gamma1 = alpha'_C - angle BAC``
from triangle ABC and ``gamma2 = beta'_D - angle ABD`` from triangle ABD (4.2.5), the angles
taken quadrant-safe with ``atan2`` instead of ``sin^-1``.

Reference lengths: by default the ruler's certificate gives R and r1 and ``r2 = R - r1``
(the thesis's "two reference distances R and r1"), so the set-up is exactly determined;
when ``r2`` has its own accuracy it is a third, independent observation and least squares
uses the redundancy.

Appendix B's measure (``thesis_intermediate``, B.1-B.2): caldoe takes the readings and
the reference lengths as the pre-calibration's inputs, so it equals the exact worst case
(the thesis's own intermediate angles theta1, phi1 are not taken separately).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca

from caldoe.optim.angles import wrap_angle
from caldoe.optim.studies.base import (
    LabParameter,
    ObservationSpec,
    Options,
    Quantity,
    Rule,
    SetupVariable,
    Study,
    ccw_angle,
)

SETUP = (
    SetupVariable(
        "L", "mm", "Distance between the theodolite centres A and B", 1610.0, (500.0, 3000.0)
    ),
    SetupVariable("R", "mm", "Distance CE between the outer ruler marks", 1850.0, (500.0, 3000.0)),
    SetupVariable(
        "r1", "mm", "Distance CD between the first two ruler marks", 900.0, (50.0, 2950.0)
    ),
    SetupVariable(
        "X1",
        "mm",
        "Position of A's foot on the ruler line, measured from C towards E",
        100.0,
        (-1800.0, 1800.0),
    ),
    SetupVariable(
        "Y1",
        "mm",
        "Perpendicular distance of theodolite A from the ruler line",
        1500.0,
        (100.0, 4000.0),
    ),
    SetupVariable(
        "Y2",
        "mm",
        "Perpendicular distance of theodolite B from the ruler line",
        1500.0,
        (100.0, 4000.0),
    ),
)

ESTIMATES = (
    Quantity("L", "mm", "Distance between the theodolite centres (eq. 4.2.1)"),
    Quantity(
        "gamma1", "deg", "Azimuth offset of theodolite A: its reading when sighting B (eq. 4.2.5)"
    ),
    Quantity(
        "gamma2", "deg", "Azimuth offset of theodolite B: its reading when sighting A (eq. 4.2.5)"
    ),
)

UNKNOWNS = (
    Quantity("L", "mm", "Baseline"),
    Quantity("gamma1", "deg", "Offset of A"),
    Quantity("gamma2", "deg", "Offset of B"),
    Quantity("X1", "mm", "A's foot on the ruler line"),
    Quantity("Y1", "mm", "A's distance from the ruler"),
    Quantity("Y2", "mm", "B's distance from the ruler"),
    Quantity("R", "mm", "True CE"),
    Quantity("r1", "mm", "True CD"),
)

LAB = (
    LabParameter(
        "min_focus_distance_mm",
        "mm",
        "Minimum optical focusing distance Y_opt of "
        "the theodolites: Y1, Y2 >= Y_opt (thesis 5.2.9)",
        1400.0,
    ),
    LabParameter("min_mark_spacing_mm", "mm", "Smallest distance between two ruler marks", 50.0),
)


def _options(context: Mapping[str, Any]) -> Options:
    """r2 is an observation of its own when the instrument states its accuracy."""
    return (("r2_observed", "r2" in context.get("named_lengths", ())),)


def _r2_observed(opts: Options) -> bool:
    return bool(dict(opts).get("r2_observed", False))


def _observations(opts: Options) -> tuple[ObservationSpec, ...]:
    obs = [
        ObservationSpec(f"alpha_{p}", "deg", "azimuth", f"Azimuth of mark {p} read at A")
        for p in "CDE"
    ] + [
        ObservationSpec(f"beta_{p}", "deg", "azimuth", f"Azimuth of mark {p} read at B")
        for p in "CDE"
    ]
    obs += [
        ObservationSpec("R", "mm", "length", "Reference length CE of the ruler", "R"),
        ObservationSpec("r1", "mm", "length", "Reference length CD of the ruler", "r1"),
    ]
    if _r2_observed(opts):
        obs.append(ObservationSpec("r2", "mm", "length", "Reference length DE", "r2"))
    return tuple(obs)


def _geometry(L: ca.SX, R: ca.SX, r1: ca.SX, X1: ca.SX, Y1: ca.SX, Y2: ca.SX):  # type: ignore[no-untyped-def]
    """Points and the R_f axes in the ruler frame (A at the origin)."""
    dy = Y1 - Y2
    xb = ca.sqrt(L**2 - dy**2)
    marks = {"C": (-X1, Y1), "D": (r1 - X1, Y1), "E": (R - X1, Y1)}
    ex = (xb / L, dy / L)  # unit vector A -> B
    ey = (-dy / L, xb / L)  # R_f's Y axis, towards the ruler
    return marks, (xb, dy), ex, ey


def _azimuths(L, R, r1, X1, Y1, Y2, g1, g2):  # type: ignore[no-untyped-def]
    marks, b, ex, ey = _geometry(L, R, r1, X1, Y1, Y2)
    out_a, out_b = [], []
    for p in "CDE":
        x, y = marks[p]
        out_a.append(g1 + ca.atan2(x * ey[0] + y * ey[1], x * ex[0] + y * ex[1]))
        vx, vy = x - b[0], y - b[1]
        out_b.append(g2 + ca.atan2(vx * ey[0] + vy * ey[1], -(vx * ex[0] + vy * ex[1])))
    return out_a + out_b


def _forward(u: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    L, g1, g2, X1, Y1, Y2, R, r1 = (u[i] for i in range(8))
    m = _azimuths(L, R, r1, X1, Y1, Y2, g1, g2) + [R, r1]
    if _r2_observed(opts):
        m.append(R - r1)
    return ca.vertcat(*m)


def _truth(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    L, R, r1, X1, Y1, Y2 = (s[i] for i in range(6))
    return ca.vertcat(L, 0, 0, X1, Y1, Y2, R, r1)


def _readings(s: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    return _forward(_truth(s, b, opts), b, opts)


def _triangle_at_c(d1: ca.SX, d2: ca.SX, R: ca.SX, r1: ca.SX, r2: ca.SX):  # type: ignore[no-untyped-def]
    """Angle at C (theta), angle at E (phi) and the distance from C (eqs. 4.2.2-4.2.3)."""
    total = d1 + d2
    theta = ca.atan2(
        r2 * ca.sin(d1) * ca.sin(total), r1 * ca.sin(d2) - r2 * ca.sin(d1) * ca.cos(total)
    )
    phi = ca.pi - total - theta
    return theta, phi, R * ca.sin(phi) / ca.sin(total)


def _closed_form(m: ca.SX, b: ca.SX, opts: Options) -> ca.SX:
    aC, aD, aE, bC, bD, bE, R, r1 = (m[i] for i in range(8))
    r2 = m[8] if _r2_observed(opts) else R - r1
    a1, a2 = wrap_angle(aC - aD), wrap_angle(aD - aE)  # (4.2.4)
    b1, b2 = wrap_angle(bD - bC), wrap_angle(bE - bD)
    th1, _, ac = _triangle_at_c(a1, a2, R, r1, r2)
    th2, _, bc = _triangle_at_c(b1, b2, R, r1, r2)
    A = (ac * ca.cos(th1), -ac * ca.sin(th1))  # C at the origin, x along CE
    B = (bc * ca.cos(th2), -bc * ca.sin(th2))
    L = ca.sqrt((A[0] - B[0]) ** 2 + (A[1] - B[1]) ** 2)  # (4.2.1)
    ab, ac_vec = (B[0] - A[0], B[1] - A[1]), (-A[0], -A[1])
    gamma1 = wrap_angle(aC - ccw_angle(ab, ac_vec))  # (4.2.5), triangle ABC
    ba, bd = (A[0] - B[0], A[1] - B[1]), (r1 - B[0], -B[1])
    gamma2 = wrap_angle(bD + ccw_angle(ba, bd))  # (4.2.5), triangle ABD; clockwise = -ccw
    return ca.vertcat(L, gamma1, gamma2)


def _domain(s: ca.SX, b: ca.SX, opts: Options) -> list[Rule]:
    L, R, r1, X1, Y1, Y2 = (s[i] for i in range(6))
    rules = [
        Rule("L_positive", "setup.L", "L must be positive", L, 1.0),
        Rule("r1_positive", "setup.r1", "r1 must be positive", r1, 1.0),
        Rule(
            "r1_below_R",
            "setup.r1",
            "r1 must be smaller than R (D lies between C and E)",
            R - r1,
            1.0,
        ),
        Rule("Y1_positive", "setup.Y1", "Y1 must be positive (the ruler in front of A)", Y1, 1.0),
        Rule("Y2_positive", "setup.Y2", "Y2 must be positive (the ruler in front of B)", Y2, 1.0),
        Rule(
            "baseline_exists_1", "setup.L", "|Y1 - Y2| must be smaller than L", L - (Y1 - Y2), 1.0
        ),
        Rule(
            "baseline_exists_2", "setup.L", "|Y1 - Y2| must be smaller than L", L + (Y1 - Y2), 1.0
        ),
    ]
    marks, _, ex, ey = _geometry(L, R, r1, X1, Y1, Y2)
    for p, (x, y) in marks.items():
        rules.append(
            Rule(
                f"{p}_in_front",
                "setup.X1",
                f"ruler mark {p} must lie in front of the theodolite baseline AB",
                x * ey[0] + y * ey[1],
                10.0,
            )
        )
    return rules


def _lab(s: ca.SX, b: ca.SX, lab: Mapping[str, ca.SX], opts: Options) -> list[Rule]:
    L, R, r1, X1, Y1, Y2 = (s[i] for i in range(6))
    f, sp = lab["min_focus_distance_mm"], lab["min_mark_spacing_mm"]
    return [
        Rule("focus_Y1", "setup.Y1", "Y1 >= min_focus_distance_mm", Y1 - f),
        Rule("focus_Y2", "setup.Y2", "Y2 >= min_focus_distance_mm", Y2 - f),
        Rule("mark_spacing_CD", "setup.r1", "r1 >= min_mark_spacing_mm", r1 - sp),
        Rule("mark_spacing_DE", "setup.r1", "R - r1 >= min_mark_spacing_mm", R - r1 - sp),
    ]


PRECALIBRATION = Study(
    name="precalibration",
    title="Pre-calibration of the theodolite baseline L and azimuth offsets gamma1, gamma2",
    reference="Rajagopalan 1986, sections 4.2, 5.2, A.1, B.1-B.2",
    setup=SETUP,
    estimates=ESTIMATES,
    inputs=(),
    unknowns=UNKNOWNS,
    estimate_index=(0, 1, 2),
    region=(),
    lab_parameters=LAB,
    observations=_observations,
    readings=_readings,
    closed_form=_closed_form,
    truth=_truth,
    forward=_forward,
    domain=_domain,
    lab=_lab,
    options_from=_options,
)
