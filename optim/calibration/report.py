"""How the chapter-6 studies report a set of poses: criteria, observability, parameters."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.calibration.inputs import thesis_name, to_api, unit_of
from caldoe.optim.identification import (
    CalibrationModel,
    Identifiability,
    criteria,
    identifiability,
    observability,
    predicted_covariance,
    whitener,
)
from caldoe.optim.identification.identify import column_scales
from caldoe.optim.identification.measurement import PointInstrument


def finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def identifiability_out(ident: Identifiability) -> dict[str, Any]:
    return {
        "rank": ident.rank,
        "base": list(ident.base),
        "dependent": list(ident.dependent),
        "combinations": [
            {
                "dependent": c.dependent,
                "base": list(c.base),
                "coefficients": list(c.coefficients),
                "text": c.describe(),
            }
            for c in ident.combinations
        ],
        "condition_number": finite(ident.condition),
    }


def observability_out(jw: np.ndarray, names: tuple[str, ...], n: int) -> dict[str, Any]:
    o = observability(jw, names, n)
    return {
        **{k: o[k] for k in ("O1", "O2", "O3", "O4", "O5")},
        "condition_number": finite(o["condition_number"]),
    }


def parameters_out(
    request: Mapping[str, Any],
    model: CalibrationModel,
    std: np.ndarray,
    values: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    return [
        {
            "name": name,
            "thesis_name": thesis_name(request, name),
            "unit": unit_of(name),
            "nominal": to_api(name, float(model.nominal[i])),
            "value": None if values is None else to_api(name, float(values[i])),
            "std": to_api(name, float(std[i])),
        }
        for i, name in enumerate(model.identify)
    ]


def assess(
    request: Mapping[str, Any], model: CalibrationModel, pair: PointInstrument, joints: np.ndarray
) -> dict[str, Any]:
    """A set of poses judged with the joint covariance of their points (baseline shared):
    the parameters' uncertainty of the weighted least squares that uses it."""
    points = model.positions(joints)
    n = joints.shape[0]
    jac = model.jacobians(joints).reshape(3 * n, -1)
    own = pair.covariances(points)
    jw = whitener(own, n) @ jac
    ident = identifiability(jw, model.identify)
    scale = column_scales(model.identify)
    info = (jw / scale).T @ (jw / scale)
    vals = criteria(info)
    std = np.zeros(len(model.identify))
    cov = None
    if ident.rank == len(model.identify):
        cov = predicted_covariance(jac, pair.joint_covariance(points))
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return {
        "values": {"A": finite(vals["A"]), "D": finite(vals["D"]), "E": vals["E"]},
        "observability": observability_out(jw, model.identify, n),
        "parameters": parameters_out(request, model, std),
        "identifiability": identifiability_out(ident),
        "task_space": None if cov is None else task_space(request, model, cov),
    }


def task_space(
    request: Mapping[str, Any], model: CalibrationModel, cov: np.ndarray
) -> dict[str, Any] | None:
    """The predicted position uncertainty of the calibrated robot over the work envelope
    the request gives (``task_space.joints``, degrees): at each pose
    ``sigma_P = sqrt(tr(J Sigma_theta J^T))`` with ``J`` the tool point's sensitivity to the
    identified parameters and ``Sigma_theta`` their covariance; its largest and RMS."""
    spec = request.get("task_space")
    if not spec:
        return None
    from caldoe.optim.calibration.inputs import joint_rows

    joints = joint_rows(model.robot, spec["joints"], "task_space.joints")
    jac = model.jacobians(joints)  # (n, 3, k)
    per = np.sqrt(np.maximum(np.einsum("nik,kl,nil->n", jac, cov, jac), 0.0))
    return {
        "poses": int(per.size),
        "max_mm": float(per.max()),
        "rms_mm": float(np.sqrt(np.mean(per**2))),
    }
