"""``pose_design``: calibration poses that make the identified parameters most precise.

Plain data in and out (degrees, mm).  A pool of candidate poses (given, or sampled in the
joint limits), the theodolites' covariance at each pose's tool point, and the convex
relaxation / greedy / exchange / Ipopt chain of :mod:`optim.identification.design`.  The answer
judges the chosen poses (and the user's own, when given) with the joint covariance of
their points, baseline correlations included.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.stats import qmc

from caldoe.optim import budget
from caldoe.optim.calibration.inputs import joint_rows, measurement_from, model_from
from caldoe.optim.calibration.report import assess
from caldoe.optim.calibration.station_and_poses import alternate
from caldoe.optim.calibration.validation import validation_poses
from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification.design import design_poses
from caldoe.optim.studies.robot_input import joint_units

NAME = "pose_design"
TITLE = "Calibration pose design (A-, D-, E-optimal, instrument-aware)"
REFERENCE = "Rajagopalan 1986, chapter 6; Borm & Menq 1991; Sun & Hollerbach 2008"


def _time_limit(request: Mapping[str, Any]) -> float:
    """The request's own limit, capped by what is left of the server's budget."""
    own = float(request.get("time_limit_s", 120.0))
    left = budget.remaining()
    return own if left is None else min(own, left)


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    model = model_from(request)
    pair = measurement_from(request)  # the theodolites, or the request's tracker
    robot = model.robot
    units = joint_units(robot)
    spec = dict(request.get("candidates") or {})
    limits = np.asarray(spec.get("joint_limits") or [[-180.0, 180.0]] * robot.dof, dtype=float)
    if limits.shape != (robot.dof, 2) or np.any(limits[:, 0] > limits[:, 1]):
        raise InvalidInput("candidates.joint_limits", f"needs {robot.dof} pairs [low, high]")
    limits = limits * units[:, None]
    if spec.get("joints") is not None:
        cand = joint_rows(robot, spec["joints"], "candidates.joints")
    else:
        count = int(spec.get("count", 1000))
        m = max(1, math.ceil(math.log2(max(count, 2))))
        u = qmc.Sobol(robot.dof, scramble=True, seed=int(spec.get("seed", 0))).random_base2(m)
        cand = limits[:, 0] + u[:count] * (limits[:, 1] - limits[:, 0])
    theirs = None
    if request.get("compare_poses"):  # a cheap check, before the design's expensive work
        theirs = joint_rows(robot, request["compare_poses"], "compare_poses")
        seen = pair.visibility(model.positions(theirs))
        if not seen.all():
            raise InvalidInput(
                "compare_poses",
                f"the {_who(request)} cannot see poses {np.flatnonzero(~seen).tolist()}",
            )
    bounds = {
        key: _bounds(request.get(key), names, current, key)
        for key, names, current in (
            ("placement_bounds", ("X_c1", "Y_c1", "Z_c1"), model.placement[:3]),
            ("tool_bounds", ("X_t", "Y_t", "Z_t"), model.tool_point),
        )
    }

    def designed(instrument: Any) -> Any:
        return design_poses(
            model,
            instrument,
            cand,
            int(request.get("poses", 20)),
            request.get("criterion", "D"),
            limits=limits,
            refine_joints=_refine(request),
            placement_bounds=bounds.get("placement_bounds"),
            tool_bounds=bounds.get("tool_bounds"),
            weighting=_weighting(request),
            time_limit_s=_time_limit(request),
        )

    station = None
    region = (request.get("tracker") or {}).get("region")
    if region:  # the station and the poses together (:mod:`.station_and_poses`)
        box = (np.asarray(region["min"], dtype=float), np.asarray(region["max"], dtype=float))
        if box[0].shape != (3,) or box[1].shape != (3,) or np.any(box[0] > box[1]):
            raise InvalidInput("tracker.region", "needs min and max (x, y, z), min <= max")
        start = np.asarray(pair.pose[:3])
        pair, d, rounds = alternate(model, pair, box, designed, request.get("criterion", "D"))
        station = {
            "initial": start.tolist(),
            "station": list(pair.pose[:3]),
            "rounds": rounds,
            "monotone": all(b["value"] >= a["value"] for a, b in zip(rounds, rounds[1:])),
        }
    else:
        d = designed(pair)
    cov = pair.covariances(d.points)
    validation = _validation(request, model, pair, cand, d.joints, units)
    poses = [
        {
            "joints": [float(x) for x in d.joints[i] / units],
            "candidate": _candidate_index(cand, d.joints[i]),
            "point": [float(x) for x in d.points[i]],
            "point_std": [float(x) for x in np.sqrt(np.diag(cov[i]))],
        }
        for i in range(d.n)
    ]
    comparison = None if theirs is None else assess(request, model, pair, theirs)
    ref = d.refinement
    return {
        "study": NAME,
        "robot": robot.name if isinstance(request.get("robot"), str) else "custom",
        "criterion": d.criterion,
        "weighting": _weighting(request),
        "instrument": _who(request),
        "poses": poses,
        "placement": dict(zip(("X_c1", "Y_c1", "Z_c1"), map(float, d.placement), strict=True)),
        "tool": dict(zip(("X_t", "Y_t", "Z_t"), map(float, d.tool_point), strict=True)),
        "status": d.status,
        "message": d.message,
        "relaxation_bound": None if d.relaxation is None else d.relaxation.bound,
        "gap": d.gap,
        "steps": d.steps,
        "solver": {
            "relaxation": "none" if d.relaxation is None else d.relaxation.solver,
            "relaxation_status": "failed" if d.relaxation is None else d.relaxation.status,
            "relaxation_iterations": 0 if d.relaxation is None else d.relaxation.iterations,
            # what failed before the answer's solver, or why there is no bound at all
            "relaxation_failures": (
                d.message if d.relaxation is None else "; ".join(d.relaxation.failures)
            ),
            "refinement_status": ref.status if ref else "not run",
            "refinement_iterations": ref.iterations if ref else 0,
        },
        "design": assess(request, d.model, pair, d.joints),
        "comparison": comparison,
        "candidates": {"given": int(cand.shape[0]), "not_visible": d.not_visible},
        "validation": validation,
        "station_design": station,
        "timings_s": d.timings_s,
    }


def _validation(
    request: Mapping[str, Any],
    model: Any,
    pair: Any,
    cand: np.ndarray,
    chosen: np.ndarray,
    units: np.ndarray,
) -> dict[str, Any]:
    """ISO 9283's five test poses (:mod:`.validation`) from the candidates the instrument
    sees and the design did not choose, over the task space (else the visible candidates)."""
    points = model.positions(cand)
    seen = np.asarray(pair.visibility(points), dtype=bool)
    taken = np.array([np.any(np.all(np.isclose(q, chosen, atol=1e-9), axis=1)) for q in cand])
    available = seen & ~taken
    spec = request.get("task_space")
    envelope = (
        model.positions(joint_rows(model.robot, spec["joints"], "task_space.joints"))
        if spec
        else points[seen]
    )
    out = validation_poses(cand, points, available, envelope)
    for p in out["points"]:
        i = p.pop("index")
        p["joints"] = [float(x) for x in cand[i] / units]
        p["point"] = [float(x) for x in points[i]]
    return out


def _refine(request: Mapping[str, Any]) -> bool:
    """Ipopt's refinement off the pool: as asked; by default only for a sampled pool (given
    candidates are a measured pool, and a measured pose must stay one)."""
    asked = request.get("refine")
    if asked is None:
        return (request.get("candidates") or {}).get("joints") is None
    return bool(asked)


def _candidate_index(cand: np.ndarray, joints: np.ndarray) -> int | None:
    """The index of the candidate a chosen pose is (to 1e-9), or ``None`` if refined off."""
    hit = np.flatnonzero(np.all(np.abs(cand - joints) <= 1e-9, axis=1))
    return int(hit[0]) if hit.size else None


def _who(request: Mapping[str, Any]) -> str:
    return "tracker" if request.get("tracker") else "theodolites"


def _weighting(request: Mapping[str, Any]) -> str:
    """``instrument`` (each pose's point covariance: the tracker's, or the theodolites'
    triangulation) unless ``equal`` is asked."""
    tracker = bool(request.get("tracker"))
    asked = request.get("weighting") or ("instrument" if tracker else "triangulation")
    if asked == "triangulation" and tracker:
        raise InvalidInput("weighting", "a tracker does not triangulate: use instrument or equal")
    return str(asked)


def _bounds(given: Any, names: tuple[str, ...], current: Any, field: str) -> np.ndarray | None:
    """[low, high] per variable (mm); a variable left out stays where it is."""
    if not given:
        return None
    arr = np.array([given.get(n, (c, c)) for n, c in zip(names, current, strict=True)], float)
    if np.any(arr[:, 0] > arr[:, 1]):
        raise InvalidInput(field, "each bound needs low <= high")
    return arr
