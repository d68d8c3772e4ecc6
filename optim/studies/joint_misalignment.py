"""``joint_misalignment``: the misalignment terms between two joints (thesis 4.3.10-4.3.11).

From the orientations of joint j and joint j-1 measured in R_f (the ``joint_orientation``
study's theta_x, theta_y, theta_z with their covariance), the relative orientation is the
difference ``Delta theta = theta_j - theta_(j-1)`` and, comparing the differential
transformation of the A matrix with that of three small rotations (4.3.7-4.3.9),

    Delta alpha_j = Delta theta_xj,    Delta theta_j = +- sqrt(Delta theta_yj^2 + Delta theta_zj^2)

(the sign taken from ``Delta theta_zj``).  Each is given with its standard uncertainty to
first order; the two joints' covariances add (they were measured apart) unless their
cross-covariance is given.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from caldoe.optim.errors import InvalidInput

NAME = "joint_misalignment"
TITLE = "Misalignment terms between successive joints"
REFERENCE = "Rajagopalan 1986, eqs. 4.3.10-4.3.11"
_KEYS = ("theta_x", "theta_y", "theta_z")


def _orientation(spec: Any, field: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(spec, Mapping):
        raise InvalidInput(field, "needs theta_x, theta_y, theta_z (deg) and covariance")
    v = np.array([float(spec.get(k, 0.0)) for k in _KEYS])
    cov = _matrix(spec.get("covariance", np.zeros((3, 3))), f"{field}.covariance")
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T):
        raise InvalidInput(f"{field}.covariance", "must be a symmetric 3x3 matrix (deg^2)")
    if np.linalg.eigvalsh(cov).min() < -1e-12 * max(1.0, np.abs(cov).max()):
        raise InvalidInput(f"{field}.covariance", "must be positive semi-definite")
    return v, cov


def _matrix(value: Any, field: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, "must be a 3x3 matrix (deg^2)") from exc
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InvalidInput(field, "must be a 3x3 matrix of finite numbers (deg^2)")
    return m


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    a, ca = _orientation(request.get("joint"), "joint")
    b, cb = _orientation(request.get("previous"), "previous")
    cross = _matrix(request.get("cross_covariance") or np.zeros((3, 3)), "cross_covariance")
    if cross.shape != (3, 3):
        raise InvalidInput("cross_covariance", "must be a 3x3 matrix (deg^2)")
    d = a - b
    cov = ca + cb - cross - cross.T
    mag = math.hypot(d[1], d[2])
    sign = 1.0 if d[2] >= 0 else -1.0
    # d(Delta theta)/d(Delta theta_y, Delta theta_z); undefined at zero: report the bound
    grad = np.array([0.0, d[1], d[2]]) * sign / mag if mag > 0 else None
    u_theta = (
        math.sqrt(max(float(grad @ cov @ grad), 0.0))
        if grad is not None
        else math.sqrt(max(cov[1, 1] + cov[2, 2], 0.0))
    )
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return {
        "study": NAME,
        "relative": {k: float(x) for k, x in zip(_KEYS, d, strict=True)},
        "relative_std": {k: float(x) for k, x in zip(_KEYS, std, strict=True)},
        "delta_alpha_deg": float(d[0]),
        "delta_alpha_std_deg": float(std[0]),
        "delta_theta_deg": sign * mag,
        "delta_theta_std_deg": u_theta,
    }
