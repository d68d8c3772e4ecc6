"""The general estimator: weighted least squares on the forward model, batched.

Solves ``min_u (m - h(u, b))^T W (m - h(u, b))`` for many observation vectors at once by
Levenberg-Marquardt (Gauss-Newton with a per-sample damping), evaluating CasADi's mapped
forward model and its exact Jacobian.  Angular residuals are wrapped to (-pi, pi].
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.propagation.observations import FloatArray


@dataclass(frozen=True)
class LeastSquaresResult:
    """Estimates ``u`` (N, k), whether each converged (N,), iterations used."""

    u: FloatArray
    converged: np.ndarray
    iterations: int


def solve_batch(
    forward: ca.Function,
    forward_jacobian: ca.Function,
    m: FloatArray,
    b: FloatArray,
    u0: FloatArray,
    weight: FloatArray,
    angular: FloatArray,
    *,
    max_iter: int = 100,
    tol: float = 1e-10,
) -> LeastSquaresResult:
    """Weighted least-squares estimates for every row of ``m`` (shape (N, n)).

    A row has converged when its last accepted step moved every unknown by less than
    ``tol`` relative (the error left is then of the order of ``tol`` squared), or when the
    cost can no longer decrease.

    ``b`` (N, p) are the carried-in inputs of each row, ``u0`` (N, k) the starting points,
    ``weight`` (n, n) the weight matrix, ``angular`` (n,) a mask of angular residuals.
    """
    n_rows, n_obs = m.shape
    k = u0.shape[1]
    mask = np.asarray(angular, dtype=bool)
    u = u0.astype(float).copy()
    lam = np.full(n_rows, 1e-9)
    done = np.zeros(n_rows, dtype=bool)

    def residual(uu: FloatArray) -> FloatArray:
        r = m - evaluate_rows(forward, uu, b)[0]
        r[:, mask] = np.angle(np.exp(1j * r[:, mask]))
        return r

    r = residual(u)
    cost = np.sum((r @ weight) * r, axis=1)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        H = evaluate_rows(forward_jacobian, u, b)[0].transpose(0, 2, 1)  # (N, n_obs, k)
        HtW = H.transpose(0, 2, 1) @ weight
        A = HtW @ H
        g = (HtW @ r[:, :, None])[:, :, 0]
        diag = np.diagonal(A, axis1=1, axis2=2)
        damped = A + (lam[:, None] * np.maximum(diag, 1e-300))[:, :, None] * np.eye(k)
        with np.errstate(all="ignore"):
            try:
                step = np.linalg.solve(damped, g[:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:
                step = np.stack([np.linalg.lstsq(d, gg, rcond=None)[0] for d, gg in zip(damped, g)])
        step[done] = 0.0
        trial = u + step
        with np.errstate(all="ignore"):
            r_new = residual(trial)
            cost_new = np.sum((r_new @ weight) * r_new, axis=1)
        better = np.isfinite(cost_new) & (cost_new <= cost)
        u[better] = trial[better]
        r[better] = r_new[better]
        small = np.max(np.abs(step) / np.maximum(1.0, np.abs(u)), axis=1) < tol
        stalled = ~better & (np.abs(cost_new - cost) <= 1e-12 * np.maximum(cost, 1e-300))
        done |= small | stalled | (cost <= 1e-28)
        cost = np.where(better, cost_new, cost)
        lam = np.where(better, np.maximum(lam / 3.0, 1e-12), np.minimum(lam * 4.0, 1e12))
        if done.all():
            break
    return LeastSquaresResult(u=u, converged=done, iterations=it)
