"""Observability indices and optimal-design criteria of a set of calibration poses.

With ``sigma_1 >= ... >= sigma_k`` the singular values of the scaled, whitened
identification Jacobian of ``N`` poses (columns in mm per unit, angles at a 1 m lever):

* O1 = (sigma_1 ... sigma_k)^(1/k) / sqrt(N)   (Borm and Menq 1991; D-optimality)
* O2 = sigma_k / sigma_1                        (inverse condition number)
* O3 = sigma_k                                  (minimum singular value; E-optimality)
* O4 = sigma_k^2 / sigma_1                      (noise amplification, Nahvi and Hollerbach 1996)
* O5 = 1 / (1/sigma_1 + ... + 1/sigma_k)        (A-optimality, Sun and Hollerbach 2008)

and, on the information matrix ``M = J^T W J`` in the parameters' own units: the A-criterion
``trace(M^-1)``, the D-criterion ``log det M`` and the E-criterion ``lambda_min(M)``.
"""

from __future__ import annotations

import numpy as np

from caldoe.optim.identification.identify import column_scales
from caldoe.optim.propagation.observations import FloatArray


def observability(
    whitened: FloatArray, names: list[str] | tuple[str, ...], n_poses: int
) -> dict[str, float]:
    """O1-O5 and the condition number of a whitened Jacobian (3N, k)."""
    sv = np.linalg.svd(whitened / column_scales(names), compute_uv=False)
    k = sv.size
    smin = float(sv[-1])
    with np.errstate(divide="ignore"):
        o1 = float(np.exp(np.mean(np.log(sv))) / np.sqrt(n_poses)) if smin > 0 else 0.0
        o5 = float(1.0 / np.sum(1.0 / sv)) if smin > 0 else 0.0
    return {
        "O1": o1,
        "O2": smin / float(sv[0]),
        "O3": smin,
        "O4": smin**2 / float(sv[0]),
        "O5": o5,
        "condition_number": float(sv[0] / smin) if smin > 0 else float("inf"),
        "parameters": float(k),
    }


def criteria(information: FloatArray) -> dict[str, float]:
    """A (trace of the covariance), D (log det of the information), E (its smallest
    eigenvalue) of an information matrix."""
    w = np.linalg.eigvalsh(0.5 * (information + information.T))
    if w[0] <= 0:
        return {"A": float("inf"), "D": float("-inf"), "E": float(max(w[0], 0.0))}
    return {"A": float(np.sum(1.0 / w)), "D": float(np.sum(np.log(w))), "E": float(w[0])}
