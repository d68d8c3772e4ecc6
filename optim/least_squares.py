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

    diagonal = np.count_nonzero(weight - np.diag(np.diagonal(weight))) == 0
    w_diag = np.diagonal(weight).copy()

    def residual(rows: FloatArray, uu: FloatArray) -> FloatArray:
        r = m[rows] - evaluate_rows(forward, uu, b[rows])[0]
        r[:, mask] = np.angle(np.exp(1j * r[:, mask]))
        return r

    everyone = np.arange(n_rows)
    r = residual(everyone, u)
    cost = np.sum((r @ weight) * r, axis=1)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        act = np.flatnonzero(~done)  # rows that have converged are left alone
        ua = u[act]
        H = evaluate_rows(forward_jacobian, ua, b[act])[0].transpose(0, 2, 1)  # (A, n_obs, k)
        Ht = H.transpose(0, 2, 1)
        HtW = Ht * w_diag if diagonal else Ht @ weight  # independent readings: a scaling
        A = HtW @ H
        g = (HtW @ r[act][:, :, None])[:, :, 0]
        diag = np.diagonal(A, axis1=1, axis2=2)
        damped = A + (lam[act, None] * np.maximum(diag, 1e-300))[:, :, None] * np.eye(k)
        with np.errstate(all="ignore"):
            try:
                step = np.linalg.solve(damped, g[:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:
                step = np.stack([np.linalg.lstsq(d, gg, rcond=None)[0] for d, gg in zip(damped, g)])
        trial = ua + step
        with np.errstate(all="ignore"):
            r_new = residual(act, trial)
            cost_new = np.sum((r_new @ weight) * r_new, axis=1)
        cost_a = cost[act]
        better = np.isfinite(cost_new) & (cost_new <= cost_a)
        u[act[better]] = trial[better]
        r[act[better]] = r_new[better]
        small = np.max(np.abs(step) / np.maximum(1.0, np.abs(u[act])), axis=1) < tol
        stalled = ~better & (np.abs(cost_new - cost_a) <= 1e-12 * np.maximum(cost_a, 1e-300))
        done[act] = small | stalled | (cost_a <= 1e-28)
        cost[act] = np.where(better, cost_new, cost_a)
        lam_a = lam[act]
        lam[act] = np.where(better, np.maximum(lam_a / 3.0, 1e-12), np.minimum(lam_a * 4.0, 1e12))
        if done.all():
            break
    return LeastSquaresResult(u=u, converged=done, iterations=it)
