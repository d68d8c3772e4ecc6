"""Lines of sight in the design: which pairs a layout reads, and the half-spaces that keep
them clear while the stations move.

Visibility is discrete, so the NLP does not decide it.  Each start fixes the pairs it reads
(every pair its layout can see: :func:`visible`), and keeps each of them clear of every
obstacle by one linear row: a plane that separates the sight line from the box.  Two
convex sets are disjoint exactly when such a plane exists; for a segment and an
axis-aligned box one is found among six axes (the separating-axis theorem): the box's
three face normals and the cross products of the segment with them.  The plane is put on
the box's face along its axis and the station kept on the target's side,
``n . S <= c``; the target sits on that side too, so the whole segment does.  Of the axes
that separate, the one leaving the station the widest margin is taken.  The rows are a
conservative inner approximation: a station stopped by one is re-checked at the optimum,
and the next round starts from there with the pairs that layout sees.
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
    """``n . S <= c`` (mm) keeps station ``k``'s sight line to ``target`` clear of ``box``."""

    station: int
    target: int
    box: int
    n: FloatArray
    c: float


def separating_plane(s: FloatArray, p: FloatArray, box: Box) -> tuple[FloatArray, float] | None:
    """The plane ``n . x <= c`` holding the segment ``[s, p]`` with the box beyond it
    (touching it), of the six separating axes the one with the widest margin at ``s``;
    ``None`` when none separates (the segment meets the box)."""
    lo, hi = np.asarray(box.lower), np.asarray(box.upper)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    e = np.eye(3)
    d = p - s
    axes = [e[i] for i in range(3)] + [np.cross(d, e[i]) for i in range(3)]
    best: tuple[FloatArray, float] | None = None
    best_margin = -np.inf
    for a in axes:
        norm = float(np.linalg.norm(a))
        if norm < 1e-12:
            continue
        for n in (a / norm, -a / norm):
            c = float((corners @ n).min())  # the box lies in n . x >= c
            seg = max(float(n @ s), float(n @ p))
            if seg < c:
                margin = c - float(n @ s)
                if margin > best_margin:
                    best, best_margin = (n, c), margin
    return best


def planes(
    plan: Plan, positions: FloatArray, on: np.ndarray, moving: set[int], margin_mm: float
) -> list[Plane]:
    """A separating plane, ``margin_mm`` inside, for every pair read by a moving station
    and every box; a box the whole region stays clear of needs none."""
    out = []
    pts = plan.points
    for k in sorted(moving):
        region = plan.stations[k].region
        for t in np.flatnonzero(on[k]):
            for b, box in enumerate(plan.boxes):
                if _inside(pts[t], box):
                    continue  # the target's own box (an SMR on the robot) does not block it
                found = separating_plane(positions[k], pts[t], box)
                if found is None:
                    continue  # not visible: visible() would not have set on[k, t]
                n, c = found
                if region is not None and _region_clear(region, n, c - margin_mm):
                    continue
                out.append(Plane(k, int(t), b, n, c - margin_mm))
    return out


def _inside(p: FloatArray, box: Box) -> bool:
    return bool(np.all(p >= np.asarray(box.lower)) and np.all(p <= np.asarray(box.upper)))


def _region_clear(region: object, n: FloatArray, c: float) -> bool:
    """True when every corner of the region's bounding box satisfies ``n . x <= c``."""
    lo, hi = np.asarray(region.lower), np.asarray(region.upper)  # type: ignore[attr-defined]
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return bool(np.all(corners @ n <= c))
