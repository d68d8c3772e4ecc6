"""``cross_coupling``: coupling factors between the PUMA's wrist joints (thesis 4.7, 5.6).

When joint j turns through ``theta_j``, the encoder of a mechanically coupled joint k moves
although k was not commanded.  With the k encoder read once with joint j turning and once
without (the same commanded motion of k otherwise),

    sigma_jk = (theta_k,with - theta_k,without) / theta_j           (4.7.1, 5.6.3)

in degrees of k per degree of j.  Readings may be given in degrees or as encoder counts
``xi`` with the resolution ``S_k`` (degrees per count): ``theta_k = S_k xi_k`` (4.7.1).  The
printed (4.7.1) carries a factor 360 that the worked numbers of 5.6.3 do not use
(sigma_56 = 1.802 / 10 = 0.1802); the worked numbers are followed.

Uncertainty: each encoder reading is quantized to its resolution (u = S / sqrt(12)), and the
commanded rotation of j to its own encoder's; first order,
``u(sigma)^2 = 2 (S_k / sqrt(12))^2 / theta_j^2 + sigma^2 (S_j / sqrt(12))^2 / theta_j^2``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from optim.errors import InvalidInput
from optim.propagation.measures import coverage_factor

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


def run(request: Mapping[str, Any]) -> dict[str, Any]:
    coverage = float(request.get("coverage", 0.95))
    if not 0.0 < coverage < 1.0:
        raise InvalidInput("coverage", "must lie strictly between 0 and 1")
    k = coverage_factor(coverage)
    items = list(request.get("couplings") or [])
    if not items:
        raise InvalidInput("couplings", "give at least one coupling measurement")
    return {
        "study": NAME,
        "coverage": coverage,
        "coverage_factor": k,
        "couplings": [coupling(it, f"couplings.{i}", k) for i, it in enumerate(items)],
    }
