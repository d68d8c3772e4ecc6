"""Validation poses in the manner of ISO 9283 (6.2, the test positions), disjoint from the
calibration poses: where to check the calibrated robot.

ISO 9283 tests a robot's pose accuracy at five points ``P1 .. P5`` in a cube of its
working space: ``P1`` at the centre of the cube, ``P2 .. P5`` on the diagonals of one of its
diagonal planes, at 10 % of the diagonal's length from its corners.  Here the cube is
centred on the work envelope's tool points (the ``task_space`` poses, else the visible
candidates) with its side the smallest of their 10 %-90 % spreads along X, Y and Z, and the
plane the one through the cube's lower front edge and its upper back edge (the standard's
``C1-C2-C7-C8``).  Each point is given the pose, among the candidates the instrument sees
and the calibration did not choose, whose tool point is nearest, each pose once; the
answer says how far it is from the point it stands for.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from caldoe.optim.arrays import FloatArray

#: The points' share of the diagonal from its corners (ISO 9283: 10 +/- 2 %).
CORNER_SHARE = 0.10


def iso9283_points(envelope: FloatArray) -> tuple[FloatArray, float, FloatArray]:
    """The cube's centre and side, and ``P1 .. P5`` (5, 3), from the envelope's points."""
    lo = np.percentile(envelope, 10, axis=0)
    hi = np.percentile(envelope, 90, axis=0)
    centre = envelope.mean(axis=0)
    side = float(np.min(hi - lo))
    h = side / 2.0
    # the diagonal plane through the lower front edge (y = -h, z = -h) and the upper back
    # edge (y = +h, z = +h): its corners C1, C2 (front, low) and C8, C7 (back, high)
    c1, c2 = centre + [-h, -h, -h], centre + [h, -h, -h]
    c7, c8 = centre + [h, h, h], centre + [-h, h, h]
    share = CORNER_SHARE
    p2 = c1 + share * (c7 - c1)
    p3 = c2 + share * (c8 - c2)
    p4 = c7 + share * (c1 - c7)
    p5 = c8 + share * (c2 - c8)
    return centre, side, np.array([centre, p2, p3, p4, p5])


def validation_poses(
    joints: FloatArray, points: FloatArray, available: np.ndarray, envelope: FloatArray
) -> dict[str, Any]:
    """ISO 9283's five points over ``envelope`` and, for each, the nearest of the poses
    ``joints`` (their tool ``points``) that are ``available``, each taken once."""
    centre, side, targets = iso9283_points(envelope)
    free = np.flatnonzero(available)
    chosen: list[dict[str, Any]] = []
    for name, target in zip(("P1", "P2", "P3", "P4", "P5"), targets, strict=True):
        if not free.size:
            break
        d = np.linalg.norm(points[free] - target, axis=1)
        j = int(np.argmin(d))
        i = int(free[j])
        chosen.append(
            {"name": name, "target": target.tolist(), "index": i, "distance_mm": float(d[j])}
        )
        free = np.delete(free, j)
    return {"cube_centre": centre.tolist(), "cube_side_mm": side, "points": chosen}
