"""The tracker's station and the calibration poses designed together, by alternation.

Each round (at most :data:`ROUNDS`):

1. **the station, poses fixed**: the tracker moves within its ``region`` to raise the
   design criterion of the current poses (D: ``log det M``, A: ``-tr M^-1``, with
   ``M = sum J_i^T Sigma_i(S)^-1 J_i`` and ``Sigma_i(S)`` the tracker's covariance of pose
   ``i``'s tool point from station ``S``), by Ipopt over ``S``, every pose kept in sight:
   its range and elevation rows, and for each obstacle the facet of its shadow the station
   stands beyond (:func:`optim.networks.visibility.separating_plane`), the station out of
   every obstacle;
2. **the poses, station fixed**: the pose design from the pool as the tracker at ``S`` sees
   it (relaxation, exchange, refinement).

Either step is kept only when it raises the criterion: the new station if the current
poses score better from it (and are all still seen), the new poses if they score better
than the current ones from the new station.  So the criterion never falls from one round
to the next, and the answer lists it round by round.  It stops when a round gains less
than :data:`GAIN` (relative to the criterion's scale).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim import budget
from caldoe.optim.arrays import FloatArray
from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification import CalibrationModel
from caldoe.optim.identification.design import PoseDesign, pool, value
from caldoe.optim.identification.identify import column_scales
from caldoe.optim.identification.tracker import TrackerStation
from caldoe.optim.instruments.polar import polar_function
from caldoe.optim.networks.visibility import outside_face, separating_plane

ROUNDS = 4
GAIN = 1e-4
#: How far inside its range limits and sight planes the station is kept, mm.
SLACK_MM = 1e-3


def criterion_of(
    model: CalibrationModel, tracker: TrackerStation, joints: FloatArray, criterion: str
) -> float:
    """The design criterion of ``joints`` measured from ``tracker`` (-inf when it does not
    see them all)."""
    points = model.positions(joints)
    if not tracker.visibility(points).all():
        return -np.inf
    pl = pool(model, tracker, joints, "instrument")
    return float(value(pl.information.sum(axis=0), criterion))


def station_step(
    model: CalibrationModel,
    tracker: TrackerStation,
    joints: FloatArray,
    criterion: str,
    region: tuple[FloatArray, FloatArray],
) -> FloatArray:
    """The station position (mm) that raises the criterion of ``joints`` most, within
    ``region`` (lower, upper corners) and keeping every pose in sight; the current one when
    Ipopt finds nothing better."""
    points = model.positions(joints)
    jac = model.jacobians(joints) / column_scales(model.identify)
    s = ca.SX.sym("s", 3)
    pose = ca.vertcat(s, ca.DM(tracker.pose[3:]))
    polar = polar_function()
    info = ca.SX.zeros(jac.shape[2], jac.shape[2])
    rows: list[ca.SX] = []
    now = np.asarray(tracker.pose[:3], dtype=float)
    sight = tracker.sight
    for i, p in enumerate(points):
        m, _, jp = polar(pose, ca.DM(p))
        var = ca.vertcat(
            *(tracker.instrument.standard_expression(k, m[2], m[1]) ** 2 for k in ("hz", "v", "d"))
        )
        # Sigma^-1 = J^T diag(1/var) J (J = dm/dP, square)
        w = jp.T @ ca.diag(1.0 / var) @ jp
        info += ca.DM(jac[i]).T @ w @ ca.DM(jac[i])
        d = ca.DM(p) - s
        dist = ca.sqrt(ca.sumsqr(d))
        # each rule kept a little inside, so that the re-check never finds a pose just out
        rows.append((dist - max(sight.min_range_mm, 1.0) - SLACK_MM) / 1000.0)
        if np.isfinite(sight.max_range_mm):
            rows.append((sight.max_range_mm - SLACK_MM - dist) / 1000.0)
        if sight.elevation_min_deg > -90.0:
            rows.append(d[2] / dist - np.sin(np.radians(sight.elevation_min_deg)) - 1e-6)
        if sight.elevation_max_deg < 90.0:
            rows.append(np.sin(np.radians(sight.elevation_max_deg)) - 1e-6 - d[2] / dist)
        for box in tracker.boxes:
            found = separating_plane(now, p, box)
            if found is None:
                raise InvalidInput("tracker", f"the tracker cannot see pose {i}")
            n, c = found
            rows.append((c - SLACK_MM - ca.dot(ca.DM(n), s)) / 1000.0)
    for box in tracker.boxes:
        face = outside_face(now, box)
        if face is not None:
            rows.append((face[1] - SLACK_MM - ca.dot(ca.DM(face[0]), s)) / 1000.0)
    from caldoe.optim.identification.design import _log_det, _trace_inverse

    f = -_log_det(info) if criterion == "D" else _trace_inverse(info)
    solver = ca.nlpsol(
        "station_step",
        "ipopt",
        {"x": s, "f": f, "g": ca.vertcat(*rows)},
        {"print_time": False, "error_on_fail": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
         "ipopt.max_iter": 200, "ipopt.tol": 1e-9, "ipopt.bound_relax_factor": 0.0,
         "ipopt.constr_viol_tol": 1e-9},
    )  # fmt: skip
    lo, hi = region
    r = solver(x0=np.clip(now, lo, hi), lbx=lo, ubx=hi, lbg=1e-9, ubg=np.inf)
    if not solver.stats().get("success", False):
        return now
    return np.clip(np.asarray(r["x"]).ravel(), lo, hi)


def moved(tracker: TrackerStation, where: FloatArray) -> TrackerStation:
    return dataclasses.replace(tracker, pose=(*(float(v) for v in where), *tracker.pose[3:]))


def alternate(
    model: CalibrationModel,
    tracker: TrackerStation,
    region: tuple[FloatArray, FloatArray],
    design: Callable[[TrackerStation], PoseDesign],
    criterion: str,
) -> tuple[TrackerStation, PoseDesign, list[dict[str, Any]]]:
    """The rounds of the module docstring: the station and the design at the end, and the
    criterion after each step."""
    if criterion == "E":
        raise InvalidInput(
            "criterion", "the station and the poses are designed together for D or A (E's "
            "smallest eigenvalue is not smooth in the station)",
        )  # fmt: skip
    current = design(tracker)
    score = criterion_of(model, tracker, current.joints, criterion)
    history = [{"round": 0, "step": "poses", "station": list(tracker.pose[:3]), "value": score}]
    for rnd in range(1, ROUNDS + 1):
        if budget.expired():
            break
        start = score
        where = station_step(model, tracker, current.joints, criterion, region)
        there = moved(tracker, where)
        at_new = criterion_of(model, there, current.joints, criterion)
        if at_new > score:
            tracker, score = there, at_new
        history.append(
            {"round": rnd, "step": "station", "station": list(tracker.pose[:3]), "value": score}
        )
        fresh = design(tracker)
        fresh_score = criterion_of(model, tracker, fresh.joints, criterion)
        if fresh_score > score:
            current, score = fresh, fresh_score
        history.append(
            {"round": rnd, "step": "poses", "station": list(tracker.pose[:3]), "value": score}
        )
        if score - start <= GAIN * max(abs(start), 1.0):
            break
    return tracker, current, history
