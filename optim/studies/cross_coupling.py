"""``cross_coupling``: coupling factors between the PUMA's wrist joints (thesis 4.7, 5.6).

When joint j turns through ``theta_j``, the encoder of a mechanically coupled joint k moves
although k was not commanded.  With the k encoder read once with joint j turning and once
without (the same commanded motion of k otherwise),

    sigma_jk = (theta_k,with - theta_k,without) / theta_j           (4.7.1, 5.6.3)

in degrees of k per degree of j.  Readings may be given in degrees or as encoder counts
``xi`` with the resolution ``S_k`` (degrees per count): ``theta_k = S_k xi_k`` (4.7.1).  The
printed (4.7.1) carries a factor 360 that the worked numbers of 5.6.3 do not use
(sigma_56 = 1.802 / 10 = 0.1802); the worked numbers are followed.

The compensation check (4.7.2): with j and k turned together, the k reading should be
``theta_k + sigma_jk theta_j``; what it differs by is the correction still to make.

Uncertainty: each encoder reading is quantized to its resolution (u = S / sqrt(12)), and the
commanded rotation of j to its own encoder's; first order,
``u(sigma)^2 = 2 (S_k / sqrt(12))^2 / theta_j^2 + sigma^2 (S_j / sqrt(12))^2 / theta_j^2``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.measures import coverage_factor

NAME = "cross_coupling"
TITLE = "Cross coupling factors between joints from encoder readings"
REFERENCE = "Rajagopalan 1986, sections 4.7 and 5.6"


def coupling(item: Mapping[str, Any], field: str, coverage_k: float) -> dict[str, Any]:
    j, k = int(item["joint_rotated"]), int(item["joint_read"])
    if j == k:
        raise InvalidInput(f"{field}.joint_read", "must differ from joint_rotated")
    theta_j = float(item["rotation_deg"])
    if theta_j == 0.0:
        raise InvalidInput(f"{field}.rotation_deg", "joint j must turn (rotation != 0)")
    s_k = item.get("resolution_read_deg")
    s_j = item.get("resolution_rotated_deg")
    if item.get("counts_with") is not None or item.get("counts_without") is not None:
        for name in ("counts_with", "counts_without"):
            if item.get(name) is None:
                raise InvalidInput(
                    f"{field}.{name}", "give both counts_with and counts_without (or readings)"
                )
        if s_k is None:
            raise InvalidInput(
                f"{field}.resolution_read_deg", "encoder counts need the resolution (deg/count)"
            )
        with_deg = float(s_k) * float(item["counts_with"])
        without_deg = float(s_k) * float(item["counts_without"])
    else:
        if item.get("reading_with_deg") is None or item.get("reading_without_deg") is None:
            raise InvalidInput(field, "give reading_with_deg and reading_without_deg, or counts")
        with_deg, without_deg = float(item["reading_with_deg"]), float(item["reading_without_deg"])
    delta = with_deg - without_deg
    sigma = delta / theta_j
    u = None
    if s_k is not None:
        q_k = float(s_k) / math.sqrt(12.0)
        q_j = (float(s_j) if s_j is not None else 0.0) / math.sqrt(12.0)
        u = math.sqrt(2.0 * q_k**2 + (sigma * q_j) ** 2) / abs(theta_j)
    return {
        "joints": f"{j}{k}",
        "joint_rotated": j,
        "joint_read": k,
        "delta_deg": delta,
        "sigma": sigma,
        "standard_uncertainty": u,
        "expanded_uncertainty": None if u is None else coverage_k * u,
        "per_revolution_deg": 360.0 * sigma,
    }


def compensation_check(
    item: Mapping[str, Any], field: str, found: Mapping[str, dict[str, Any]], coverage_k: float
) -> dict[str, Any]:
    """Thesis 4.7.2: joints j and k turn together through ``theta_j`` and ``theta_k``; the
    k encoder should then read ``theta_k + sigma_jk theta_j``.  The difference between the
    reading and that prediction is the correction the calibration model must still make
    (the manufacturer's compensation is off by it)."""
    j, k = int(item["joint_rotated"]), int(item["joint_read"])
    if j == k:
        raise InvalidInput(f"{field}.joint_read", "must differ from joint_rotated")
    key = f"{j}{k}"
    sigma, u_sigma = item.get("sigma"), item.get("sigma_std")
    if sigma is None:
        if key not in found:
            raise InvalidInput(
                f"{field}.sigma", f"give sigma, or a coupling measurement of joints {key}"
            )
        sigma, u_sigma = found[key]["sigma"], found[key]["standard_uncertainty"]
    theta_j, theta_k = float(item["rotation_deg"]), float(item["rotation_read_deg"])
    predicted = theta_k + float(sigma) * theta_j
    reading = float(item["reading_deg"])
    residual = reading - predicted
    s_k = item.get("resolution_read_deg")
    parts = [0.0 if s_k is None else float(s_k) / math.sqrt(12.0)]
    parts.append(0.0 if u_sigma is None else float(u_sigma) * abs(theta_j))
    u = math.sqrt(sum(x * x for x in parts)) if (s_k is not None or u_sigma is not None) else None
    return {
        "joints": key,
        "sigma": float(sigma),
        "predicted_reading_deg": predicted,
        "reading_deg": reading,
        "correction_deg": residual,
        "standard_uncertainty": u,
        "expanded_uncertainty": None if u is None else coverage_k * u,
        "significant": None if u is None else abs(residual) > coverage_k * u,
    }


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    coverage = float(request.get("coverage", 0.95))
    if not 0.0 < coverage < 1.0:
        raise InvalidInput("coverage", "must lie strictly between 0 and 1")
    k = coverage_factor(coverage)
    items = list(request.get("couplings") or [])
    checks = list(request.get("compensation_checks") or [])
    if not items and not checks:
        raise InvalidInput("couplings", "give at least one coupling measurement")
    found = [coupling(it, f"couplings.{i}", k) for i, it in enumerate(items)]
    by_joints = {c["joints"]: c for c in found}
    return {
        "study": NAME,
        "coverage": coverage,
        "coverage_factor": k,
        "couplings": found,
        "compensation_checks": [
            compensation_check(it, f"compensation_checks.{i}", by_joints, k)
            for i, it in enumerate(checks)
        ],
    }
