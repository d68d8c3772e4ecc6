"""Validation of a calibration: errors at poses it was not identified from, ISO 9283 pose
accuracy and repeatability, and an ISO 14253-1 conformity statement.

* **Errors**: ``e_i = x_measured - x_model`` at each validation pose, before (the nominal
  model) and after (the calibrated one); mean, RMS and maximum of ``|e_i|``.
* **k-fold cross-validation**: the poses split into ``k`` folds (a seeded shuffle of the
  pose names); each fold is predicted by the calibration identified from the others.
* **ISO 9283 (7.2.1, 7.2.2)**: for a pose measured ``m >= 2`` times, the barycentre
  ``x_bar`` of the attained points, ``AP = |x_bar - x_c|`` with ``x_c`` the model's point
  (the commanded pose), and ``RP = l_bar + 3 S_l`` with ``l_j = |x_j - x_bar|``.
* **ISO 14253-1 (5.2, conformity at an upper limit)**: each pose's error ``|e|`` against the
  tolerance ``T`` with ``U = k u``, ``u^2 = e_hat^T (C_model + C_meas) e_hat`` along the
  error (the calibrated model's prediction covariance and the instrument's): conforms when
  ``|e| + U <= T``, does not conform when ``|e| - U > T``, otherwise inconclusive; the set
  conforms when every pose does, does not when one does not.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np


def error_summary(errors: np.ndarray) -> dict[str, float]:
    """Mean, RMS and maximum of the error lengths (mm) of (N, 3) errors."""
    length = np.linalg.norm(errors, axis=1)
    return {
        "mean_mm": float(length.mean()),
        "rms_mm": float(np.sqrt(np.mean(length**2))),
        "max_mm": float(length.max()),
        "poses": int(length.size),
    }


def kfold_assignment(poses: tuple[str, ...], k: int, seed: int = 0) -> np.ndarray:
    """Each row's fold (0..k-1): the distinct pose names shuffled with ``seed`` and dealt
    out in turn, so the rows of one pose stay in one fold."""
    names = list(dict.fromkeys(poses))
    order = np.random.default_rng(seed).permutation(len(names))
    fold_of = {names[i]: n % k for n, i in enumerate(order)}
    return np.array([fold_of[p] for p in poses])


def iso9283(
    poses: tuple[str, ...], targets: tuple[str, ...], measured: np.ndarray, model: np.ndarray
) -> list[dict[str, Any]]:
    """AP and RP (mm) of each pose measured at least twice (module docstring)."""
    groups: dict[tuple[str, str], list[int]] = defaultdict(list)
    for i, key in enumerate(zip(poses, targets, strict=True)):
        groups[key].append(i)
    out = []
    for (pose, target), rows in groups.items():
        if len(rows) < 2:
            continue
        x = measured[rows]
        bar = x.mean(axis=0)
        length = np.linalg.norm(x - bar, axis=1)
        s_l = float(np.sqrt(np.sum((length - length.mean()) ** 2) / (len(rows) - 1)))
        out.append(
            {
                "pose": pose,
                "target": target,
                "repeats": len(rows),
                "AP_mm": float(np.linalg.norm(bar - model[rows].mean(axis=0))),
                "RP_mm": float(length.mean() + 3 * s_l),
            }
        )
    return out


def conformity(
    errors: np.ndarray,
    cov_model: np.ndarray,
    cov_meas: np.ndarray,
    tolerance: float,
    k: float = 2.0,
) -> dict[str, Any]:
    """The ISO 14253-1 statement of each pose and of the set (module docstring)."""
    length = np.linalg.norm(errors, axis=1)
    direction = errors / np.maximum(length, 1e-300)[:, None]
    u = np.sqrt(np.einsum("ni,nij,nj->n", direction, cov_model + cov_meas, direction))
    big_u = k * u
    verdicts = np.where(
        length + big_u <= tolerance,
        "conforms",
        np.where(length - big_u > tolerance, "does not conform", "inconclusive"),
    )
    if np.all(verdicts == "conforms"):
        overall = "conforms"
    elif np.any(verdicts == "does not conform"):
        overall = "does not conform"
    else:
        overall = "inconclusive"
    worst = int(np.argmax(length + big_u))
    return {
        "statement": overall,
        "tolerance_mm": tolerance,
        "coverage_factor": k,
        "rule": (
            "ISO 14253-1 at an upper specification limit: a pose conforms when |e| + U <= T, "
            "does not conform when |e| - U > T, and is inconclusive in between; U = k u with u "
            "the standard uncertainty of |e| from the calibrated model's prediction covariance "
            "and the instrument's; the set conforms when every pose conforms"
        ),
        "conforming": int(np.sum(verdicts == "conforms")),
        "not_conforming": int(np.sum(verdicts == "does not conform")),
        "inconclusive": int(np.sum(verdicts == "inconclusive")),
        "decisive_pose": worst,
        "per_pose": [
            {"error_mm": float(e), "U_mm": float(uu), "verdict": str(v)}
            for e, uu, v in zip(length, big_u, verdicts, strict=True)
        ],
    }
