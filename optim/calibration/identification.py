"""``identification``: calibration parameters from measured tool positions (thesis 6.2).

Plain data in and out (degrees, mm).  Each measured point is weighted by the theodolites'
covariance at it (with ``correlated``, by the joint covariance of all points: the shared
baseline error correlates them); parameters the poses cannot separate are named, and the
base set is identified with the others at their nominal values.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.calibration.inputs import from_api, joint_rows, measurement_from, model_from
from caldoe.optim.calibration.joint_correction import errors_from
from caldoe.optim.calibration.report import (
    identifiability_out,
    observability_out,
    parameters_out,
)
from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification import identify, whitener
from caldoe.optim.identification.correction import correct

NAME = "identification"
TITLE = "Identification of robot parameters from triangulated tool positions"
REFERENCE = "Rajagopalan 1986, sections 6.2-6.4"


def _positive_definite(cov: np.ndarray) -> bool:
    """Whether a point's 3x3 covariance is finite and positive definite (a Cholesky
    factor exists), as the whitener needs."""
    if not np.all(np.isfinite(cov)):
        return False
    try:
        np.linalg.cholesky(0.5 * (cov + cov.T))
    except np.linalg.LinAlgError:
        return False
    return True


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    model = model_from(request)
    pair = measurement_from(request)  # the theodolites, or the tracker the points are in
    joints = joint_rows(model.robot, request.get("poses"), "poses")
    if request.get("running_errors"):  # eq. 6.1: the controller's readings made true
        errors = errors_from(request["running_errors"])
        if errors.gain.size != model.robot.dof:
            raise InvalidInput(
                "running_errors.factors", f"needs the factors of {model.robot.dof} joints"
            )
        joints, _ = correct(joints, errors)
    measured = np.asarray(request.get("measured"), dtype=float)
    if measured.shape != (joints.shape[0], 3):
        raise InvalidInput("measured", "give one (X, Y, Z) point per pose")
    n = joints.shape[0]
    budget.admit(
        "poses",
        (3.0 * n) ** 2 * (4 if request.get("correlated", True) else 1),
        f"the {3 * n}x{3 * n} covariance of {n} measured points",
    )
    if not np.all(np.isfinite(measured)):
        raise InvalidInput("measured", "needs finite numbers")
    behind = measured[:, 1] <= 0.0
    if behind.any() and not request.get("tracker"):  # the theodolites look along +Y
        i = int(np.argmax(behind))
        raise InvalidInput(
            f"measured.{i}",
            f"must lie in front of the theodolites (Y > 0 in R_f), got Y = {measured[i, 1]:g} "
            "mm: a point behind or on the line through A and B cannot be triangulated",
        )
    own = pair.covariances(measured)
    singular = ~np.array([_positive_definite(c) for c in own])
    if singular.any():
        i = int(np.argmax(singular))
        raise InvalidInput(
            f"measured.{i}",
            f"the theodolites cannot triangulate this point (Y = {measured[i, 1]:g} mm): it "
            "lies so near the line through A and B that the sight lines are parallel"
            if not request.get("tracker")
            else "the tracker's covariance of this point is singular (at its centre?)",
        )
    cov = pair.shared_covariance(measured) if request.get("correlated", True) else own
    bounds, prior = _tolerances(request, model)
    r = identify(model, joints, measured, cov, bounds=bounds, prior_covariance=prior)
    jw = whitener(own, n) @ model.jacobians(joints, r.estimates).reshape(3 * n, -1)
    return {
        "study": NAME,
        "robot": model.robot.name if isinstance(request.get("robot"), str) else "custom",
        "status": r.status,
        "parameters": parameters_out(request, model, r.std, r.estimates),
        "identifiability": identifiability_out(r.identifiability),
        "observability": observability_out(jw, model.identify, n),
        "residual_rms_mm": r.residual_rms_mm,
        "chi2": r.chi2,
        "degrees_of_freedom": 3 * n - r.identifiability.rank,
        "iterations": r.iterations,
        "active_bounds": list(r.active_bounds),
        "invisible_points": int((~pair.visibility(measured)).sum()),
    }


def _tolerances(
    request: Mapping[str, Any], model: Any
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``bounds`` ({name: [low, high]}) and ``prior_std`` ({name: sigma}) in API units
    (mm, degrees) as internal arrays over the identified parameters (None when not given)."""
    names = list(model.identify)
    given_bounds = dict(request.get("bounds") or {})
    given_prior = dict(request.get("prior_std") or {})
    for field, given in (("bounds", given_bounds), ("prior_std", given_prior)):
        for name in given:
            if name not in names:
                raise InvalidInput(
                    f"{field}.{name}", f"not an identified parameter; they are {names}"
                )
    unit = np.array([from_api(n, 1.0) for n in names])
    bounds = None
    if given_bounds:
        bounds = np.tile([-np.inf, np.inf], (len(names), 1))
        for name, (low, high) in given_bounds.items():
            i = names.index(name)
            if not low <= high:
                raise InvalidInput(f"bounds.{name}", "needs low <= high")
            if not low <= model.nominal[i] / unit[i] <= high:
                raise InvalidInput(f"bounds.{name}", "must contain the nominal value")
            bounds[i] = (low * unit[i], high * unit[i])
    prior = None
    if given_prior:
        var = np.full(len(names), 1e12)  # parameters without a prior: practically free
        for name, sigma in given_prior.items():
            if not sigma > 0:
                raise InvalidInput(f"prior_std.{name}", "must be > 0")
            i = names.index(name)
            var[i] = (sigma * unit[i]) ** 2
        prior = np.diag(var)
    return bounds, prior
