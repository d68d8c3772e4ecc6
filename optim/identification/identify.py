"""Identification: weighted least squares of the calibration parameters, and identifiability.

Thesis 6.2-6.3 solves the linear model (6.6) for the PUMA's lengths, offsets, placement and
tool by linear regression on measured tool positions.  Here the same model is solved by
Gauss-Newton (one step when it is linear, a few when twists or skews are identified too),
weighted by the inverse of the measured positions' covariance, which the triangulation
study supplies per pose (or for all poses together, baseline correlations included).

Parameters the poses cannot separate are not a failure: a pivoted QR of the scaled,
whitened Jacobian finds the rank, a *base* set of identifiable parameters and, for each of
the others, the combination of base parameters it is inseparable from; the base set is then
identified with the others held at their nominal values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from optim import budget
from optim.identification.model import CalibrationModel, is_angle
from optim.propagation.observations import FloatArray

#: Column scale of angular parameters: a radian counts like this many mm (1 m lever).
ANGLE_SCALE_MM = 1000.0


@dataclass(frozen=True)
class Combination:
    """``dependent`` moves the positions exactly as ``sum(coefficient * base)`` does."""

    dependent: str
    base: tuple[str, ...]
    coefficients: tuple[float, ...]

    def describe(self) -> str:
        terms = " + ".join(f"{c:.6g} {b}" for b, c in zip(self.base, self.coefficients))
        return f"{self.dependent} is inseparable from {terms}"


@dataclass(frozen=True)
class Identifiability:
    rank: int
    base: tuple[str, ...]
    dependent: tuple[str, ...]
    combinations: tuple[Combination, ...]
    singular_values: FloatArray  # of the scaled, whitened Jacobian
    condition: float  # largest / smallest singular value (inf when rank deficient)


def column_scales(names: list[str] | tuple[str, ...]) -> FloatArray:
    """mm per unit of each parameter: 1 for lengths, :data:`ANGLE_SCALE_MM` for angles."""
    return np.array([ANGLE_SCALE_MM if is_angle(n) else 1.0 for n in names])


def identifiability(
    whitened: FloatArray, names: list[str] | tuple[str, ...], rtol: float = 1e-9
) -> Identifiability:
    """Rank, base parameters and inseparable combinations of a whitened Jacobian (3N, k)."""
    scale = column_scales(names)
    js = whitened / scale
    sv = np.linalg.svd(js, compute_uv=False)
    rank = int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0
    _, _, piv = scipy.linalg.qr(js, mode="economic", pivoting=True)
    base_idx, dep_idx = sorted(piv[:rank]), list(piv[rank:])
    combos = []
    for d in dep_idx:
        coef, *_ = np.linalg.lstsq(whitened[:, base_idx], whitened[:, d], rcond=None)
        keep = np.abs(coef * scale[base_idx]) > 1e-9 * scale[d]
        combos.append(
            Combination(
                names[d],
                tuple(names[i] for i, k in zip(base_idx, keep) if k),
                tuple(float(c) for c, k in zip(coef, keep) if k),
            )
        )
    cond = float(sv[0] / sv[-1]) if rank == len(names) else float("inf")
    return Identifiability(
        rank,
        tuple(names[i] for i in base_idx),
        tuple(names[i] for i in dep_idx),
        tuple(combos),
        sv,
        cond,
    )


def whitener(covariance: FloatArray, n_poses: int) -> FloatArray:
    """``L^-1`` with ``L L^T`` the measurement covariance, given per pose (N, 3, 3) or for all
    poses together (3N, 3N)."""
    cov = np.asarray(covariance, dtype=float)
    if cov.shape == (n_poses, 3, 3):
        cov = scipy.linalg.block_diag(*cov)
    if cov.shape != (3 * n_poses, 3 * n_poses):
        raise ValueError(f"covariance must be ({n_poses}, 3, 3) or ({3 * n_poses}, {3 * n_poses})")
    chol = np.linalg.cholesky(0.5 * (cov + cov.T))
    return scipy.linalg.solve_triangular(chol, np.eye(3 * n_poses), lower=True)


@dataclass(frozen=True)
class Identification:
    names: tuple[str, ...]  # every parameter asked for
    estimates: FloatArray  # base parameters identified, dependent ones at nominal
    covariance: FloatArray  # (k, k); zero rows and columns for dependent parameters
    identifiability: Identifiability
    residual_rms_mm: float
    chi2: float  # whitened residual sum of squares (~ 3N - rank if the weights are right)
    iterations: int
    status: str  # "identified", "rank_deficient" (base set identified), "not_converged"

    @property
    def std(self) -> FloatArray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))


def identify(
    model: CalibrationModel,
    joints: FloatArray,
    measured: FloatArray,
    covariance: FloatArray,
    *,
    start: FloatArray | None = None,
    max_iter: int = 50,
    tol: float = 1e-12,
) -> Identification:
    """Weighted least squares of ``model.identify`` from measured tool points (N, 3)."""
    qs = np.atleast_2d(np.asarray(joints, dtype=float))
    y = np.asarray(measured, dtype=float).reshape(-1)
    n = qs.shape[0]
    winv = whitener(covariance, n)
    names = list(model.identify)
    theta = model.nominal.copy() if start is None else np.asarray(start, dtype=float).copy()
    jac = model.jacobians(qs, theta).reshape(3 * n, -1)
    ident = identifiability(winv @ jac, names)
    base = [names.index(b) for b in ident.base]
    status, it = "not_converged", 0
    while it < max_iter:
        budget.check("the Gauss-Newton identification", "poses")
        it += 1
        r = winv @ (model.positions(qs, theta).reshape(-1) - y)
        jw = winv @ model.jacobians(qs, theta).reshape(3 * n, -1)[:, base]
        step, *_ = np.linalg.lstsq(jw, -r, rcond=None)
        theta[base] += step
        if np.all(np.abs(step) <= tol * np.maximum(1.0, np.abs(theta[base]))):
            status = "identified" if ident.rank == len(names) else "rank_deficient"
            break
    res = model.positions(qs, theta).reshape(-1) - y
    jw = winv @ model.jacobians(qs, theta).reshape(3 * n, -1)[:, base]
    cov = np.zeros((len(names), len(names)))
    cov[np.ix_(base, base)] = np.linalg.inv(jw.T @ jw)
    rw = winv @ res
    return Identification(
        tuple(names),
        theta,
        cov,
        ident,
        float(np.sqrt(np.mean(res**2))),
        float(rw @ rw),
        it,
        status,
    )


def predicted_covariance(
    jacobian: FloatArray, true_covariance: FloatArray, weight_covariance: FloatArray | None = None
) -> FloatArray:
    """Covariance of the weighted least-squares estimate before measuring.

    ``jacobian`` is (3N, k), ``true_covariance`` the (3N, 3N) covariance of the measured
    points.  With weights from ``weight_covariance`` (default: the true one) it is the
    sandwich ``H Sigma H^T``, ``H = (J^T W J)^-1 J^T W``: what an estimator that ignores part
    of the covariance (equal weights, or no baseline correlation) really achieves.
    """
    w = np.linalg.inv(true_covariance if weight_covariance is None else weight_covariance)
    info = jacobian.T @ w @ jacobian
    h = np.linalg.solve(info, jacobian.T @ w)
    return h @ true_covariance @ h.T
