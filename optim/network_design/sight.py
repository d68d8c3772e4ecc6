"""Lines of sight in the design: which pairs a layout reads, and the half-spaces that keep
them clear while the stations move.

Visibility is discrete, so the NLP does not decide it.  Each start fixes the pairs it reads
(every pair its layout can see: :func:`visible`), and keeps each of them clear of every
obstacle by one linear row ``n . S <= c``: a facet of the box's shadow seen from the
target (:func:`separating_plane`), the one the station stands furthest beyond.  The rows
are an inner approximation of the clear region (a union of half-spaces, of which a start
keeps one): the optimum is re-checked, and the next round starts from there with the
pairs and the planes that layout has.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.network_design.plan import Plan
from caldoe.optim.networks.visibility import Box, hidden_reasons


def visible(plan: Plan, positions: FloatArray) -> np.ndarray:
    """``on[k, t]``: station ``k`` at ``positions[k]`` sees target ``t`` (range, elevation,
    acceptance, obstacles)."""
    on = np.zeros((len(plan.stations), len(plan.targets)), dtype=bool)
    for k, ds in enumerate(plan.stations):
        reasons = hidden_reasons(
            positions[k], plan.points, list(plan.normals), ds.sight, plan.boxes
        )
        on[k] = [r is None for r in reasons]
    return on


def reasons(plan: Plan, positions: FloatArray) -> list[dict[str, str]]:
    """Every pair the layout cannot read, with why."""
    out = []
    for k, ds in enumerate(plan.stations):
        why = hidden_reasons(positions[k], plan.points, list(plan.normals), ds.sight, plan.boxes)
        out += [
            {"station": ds.station.name, "target": t.name, "reason": r}
            for t, r in zip(plan.targets, why, strict=True)
            if r is not None
        ]
    return out


@dataclass(frozen=True)
class Plane:
    """``n . S <= c`` (mm) keeps station ``k``'s sight line to ``target`` clear of ``box``
    (``target`` -1: keeps the station itself out of the box)."""

    station: int
    target: int
    box: int
    n: FloatArray
    c: float


def separating_plane(
    s: FloatArray, p: FloatArray, box: Box, avoid: FloatArray | None = None
) -> tuple[FloatArray, float] | None:
    """The half-space ``n . x <= c`` that keeps a station at ``s`` seeing the target at ``p``
    past ``box``, of the widest margin at ``s``; ``None`` when the box blocks the line.

    The blocked stations form a convex set, the box's *shadow* seen from the target (every
    point whose segment to ``p`` meets the box).  Its facets are the box's faces that face
    the target and the planes through the target tangent to the box along an edge (the
    silhouette); the shadow is the intersection of the half-spaces on the box's side of
    them, so a station outside it lies beyond one of them, and the plane it lies beyond
    keeps the segment clear (the target lies on or behind it as well).  Those planes are
    the shadow's own boundary, so a station stopped by one is stopped by the obstacle
    itself, not by an approximation of it.  ``avoid``: a normal not to take again (the
    plane a station stands on at an edge of the shadow, where another facet lets it on)."""
    lo, hi = np.asarray(box.lower), np.asarray(box.upper)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    best: tuple[FloatArray, float] | None = None
    best_margin = 0.0 if avoid is None else -1e-6 * float(np.linalg.norm(hi - lo))

    def other(n: FloatArray) -> bool:
        return avoid is None or float(n @ avoid) < 1.0 - 1e-9

    e = np.eye(3)
    for i in range(3):  # the faces the target sees: both ends beyond one
        for n, c in ((e[i], lo[i]), (-e[i], -hi[i])):
            if n @ p <= c:
                margin = c - float(n @ s)
                if margin > best_margin and other(n):
                    best, best_margin = (n, float(c)), margin
    size = float(np.linalg.norm(hi - lo))
    for a, b in _edges(corners):  # the silhouette: planes through the target and an edge
        n = np.cross(b - a, a - p)
        norm = float(np.linalg.norm(n))
        if norm < 1e-12 * size * size:
            continue
        n = n / norm
        c = float(n @ p)
        side = corners @ n - c
        if np.all(side >= -1e-9 * size):
            pass  # the box beyond: keep n . x <= c
        elif np.all(side <= 1e-9 * size):
            n, c = -n, -c
        else:
            continue  # the plane cuts the box: not tangent
        margin = c - float(n @ s)
        if margin > best_margin and other(n):
            best, best_margin = (n, c), margin
    return best


def _edges(corners: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
    """The box's twelve edges (corners indexed by their x, y, z bits)."""
    out = []
    for i in range(8):
        for bit in (1, 2, 4):
            if not i & bit:
                out.append((corners[i], corners[i | bit]))
    return out


def planes(
    plan: Plan,
    positions: FloatArray,
    on: np.ndarray,
    moving: set[int],
    margin_mm: float,
    switch: dict[tuple[int, int, int], FloatArray] | None = None,
) -> list[Plane]:
    """A separating plane, ``margin_mm`` inside, for every pair read by a moving station
    and every box; a box the whole region stays clear of needs none.  ``switch`` names
    planes (station, target, box -> normal) that held a station at an edge of the shadow:
    another facet through that edge is taken instead where the station stands on one."""
    out = []
    pts = plan.points
    switch = switch or {}
    for k in sorted(moving):
        region = plan.stations[k].region
        for t in np.flatnonzero(on[k]):
            for b, box in enumerate(plan.boxes):
                if _inside(pts[t], box):
                    continue  # the target's own box (an SMR on the robot) does not block it
                found = None
                if (k, int(t), b) in switch:
                    found = separating_plane(positions[k], pts[t], box, switch[(k, int(t), b)])
                found = found or separating_plane(positions[k], pts[t], box)
                if found is None:
                    continue  # not visible: visible() would not have set on[k, t]
                n, c = found
                if region is not None and _region_clear(region, n, c - margin_mm):
                    continue
                out.append(Plane(k, int(t), b, n, c - margin_mm))
        for b, box in enumerate(plan.boxes):  # and the station itself stays out of every box
            face = outside_face(positions[k], box)
            if face is not None and not (region is not None and _region_clear(region, *face)):
                out.append(Plane(k, -1, b, face[0], face[1] - margin_mm))
    return out


def outside_face(s: FloatArray, box: Box) -> tuple[FloatArray, float] | None:
    """The face plane of ``box`` that ``s`` stands furthest beyond, as ``n . x <= c``;
    ``None`` when ``s`` is inside the box."""
    lo, hi = np.asarray(box.lower), np.asarray(box.upper)
    e = np.eye(3)
    best, margin = None, 0.0
    for i in range(3):
        for n, c in ((e[i], lo[i]), (-e[i], -hi[i])):
            m = float(c - n @ s)
            if m > margin:
                best, margin = (n, float(c)), m
    return best


def _inside(p: FloatArray, box: Box) -> bool:
    return bool(np.all(p >= np.asarray(box.lower)) and np.all(p <= np.asarray(box.upper)))


def _region_clear(region: object, n: FloatArray, c: float) -> bool:
    """True when every corner of the region's bounding box satisfies ``n . x <= c``."""
    lo, hi = np.asarray(region.lower), np.asarray(region.upper)  # type: ignore[attr-defined]
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return bool(np.all(corners @ n <= c))
