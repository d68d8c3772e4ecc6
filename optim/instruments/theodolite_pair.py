"""Two theodolites on a baseline: what they read of a point, and the point they triangulate.

The frame R_f has A at its origin, B at ``(L, 0, 0)`` and z up.  Theodolite A reads the
azimuth ``alpha' = gamma1 + a`` and the elevation ``phi``; B reads ``beta' = gamma2 + b``,
``a`` counter-clockwise from AB and ``b`` clockwise from BA (thesis 4.3.1, A.2).  The
baseline ``b = (L, gamma1, gamma2)`` is carried in from a pre-calibration.

The estimator (A.2.1-A.2.3) in its sine form, which stays regular at ``a = 90 deg``::

    X = L sin(b) cos(a) / sin(a + b)      (= L tan b / (tan a + tan b))
    Y = L sin(a) sin(b) / sin(a + b)      (= X tan a)
    Z = sqrt(X^2 + Y^2) tan(phi)

:func:`sight_readings` is its inverse, so ``triangulate(sight_readings(P, b), b) = P``.
Every study that triangulates (``point``, the joint and link studies) and the
identification's measurement model call these two; :func:`pair_at_points` gives the
readings and the sensitivities at many points in one call.
"""

from __future__ import annotations

from functools import cache

import casadi as ca

from caldoe.optim.angles import wrap_angle
from caldoe.optim.instruments.resolutions import ObservationSpec

#: The three readings that fix a point: azimuths at A and B, elevation at A.
OBSERVATIONS = (
    ObservationSpec("alpha", "deg", "azimuth", "Azimuth of the target read at A"),
    ObservationSpec("beta", "deg", "azimuth", "Azimuth of the target read at B"),
    ObservationSpec("phi", "deg", "elevation", "Elevation of the target read at A"),
)


def sight_readings(p: ca.SX, b: ca.SX) -> ca.SX:
    """What A and B read of a point ``p`` of R_f: ``(alpha', beta', phi)`` (A.2, inverted)."""
    X, Y, Z = p[0], p[1], p[2]
    L, g1, g2 = b[0], b[1], b[2]
    a = ca.atan2(Y, X)
    bb = ca.atan2(Y, L - X)
    phi = ca.atan2(Z, ca.sqrt(X**2 + Y**2))
    return ca.vertcat(g1 + a, g2 + bb, phi)


def triangulate(m: ca.SX, b: ca.SX) -> ca.SX:
    """The point from the readings ``m = (alpha', beta', phi)`` and the baseline (A.2.1-3)."""
    L, g1, g2 = b[0], b[1], b[2]
    a = wrap_angle(m[0] - g1)
    bb = wrap_angle(m[1] - g2)
    X = L * ca.sin(bb) * ca.cos(a) / ca.sin(a + bb)  # (A.2.1)
    Y = L * ca.sin(a) * ca.sin(bb) / ca.sin(a + bb)  # (A.2.2)
    Z = ca.sqrt(X**2 + Y**2) * ca.tan(m[2])  # (A.2.3)
    return ca.vertcat(X, Y, Z)


@cache
def pair_functions() -> dict[str, ca.Function]:
    """The pair's CasADi functions, built once:

    * ``readings(p, b) -> m``;
    * ``triangulate(m, b) -> P``;
    * ``jacobian(m, b) -> (dP/dm, dP/db)``;
    * ``at_points(p, b) -> (m0, dP/dm, dP/db)`` at the exact readings of ``p``, the
      sensitivities ``G_m, G_b`` of thesis eq. 4.3.1's propagation.
    """
    p, b, m = ca.SX.sym("p", 3), ca.SX.sym("b", 3), ca.SX.sym("m", 3)
    m0 = sight_readings(p, b)
    q = triangulate(m, b)
    jm, jb = ca.jacobian(q, m), ca.jacobian(q, b)
    d = ca.densify
    at = [d(ca.substitute(x, m, m0)) for x in (jm, jb)]
    return {
        "readings": ca.Function("pair_readings", [p, b], [d(m0)]),
        "triangulate": ca.Function("pair_triangulate", [m, b], [d(q)]),
        "jacobian": ca.Function("pair_jacobian", [m, b], [d(jm), d(jb)]),
        "at_points": ca.Function("pair_at_points", [p, b], [d(m0), *at]),
    }
