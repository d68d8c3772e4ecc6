"""Sensitivities of estimated quantities to the primitive observations.

Two routes, which must agree for an exactly determined set-up (a test holds them to it):

* through an explicit (closed-form) estimator ``q = g(m, b)``: ``J = dg/d(m, b)`` by
  CasADi's automatic differentiation;
* through the implicit-function theorem on the forward model ``m = h(u, b)`` solved by
  weighted least squares: at the solution, ``du/dm = (H^T W H)^-1 H^T W`` and
  ``du/db = -(H^T W H)^-1 H^T W dh/db`` with ``H = dh/du``, ``W = Sigma_m^-1``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray


def estimator_jacobian(
    jacobian_fn: ca.Function, m0: FloatArray, b0: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Evaluate an AD Jacobian function ``(m, b) -> (dq/dm, dq/db)`` at ``(m0, b0)``."""
    jm, jb = jacobian_fn(m0, b0)
    return np.asarray(jm.full(), dtype=float), np.asarray(jb.full(), dtype=float)


def implicit_jacobian(
    h_u: FloatArray, h_b: FloatArray, weight: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Sensitivities of the weighted least-squares estimate (implicit-function theorem).

    Parameters
    ----------
    h_u : ndarray, shape (n, k)
        ``dh/du``, forward model derivative with respect to the unknowns at the solution.
    h_b : ndarray, shape (n, p)
        ``dh/db``, derivative with respect to the carried-in inputs.
    weight : ndarray, shape (n, n)
        The weight ``W``, normally the inverse covariance of the observations.

    Returns
    -------
    du_dm : ndarray, shape (k, n)
    du_db : ndarray, shape (k, p)
    """
    gain, du_db, ok = implicit_jacobians(h_u[None], h_b[None], weight)
    if not ok[0]:
        raise InvalidInput("setup", "the unknowns are not identifiable at this geometry")
    return gain[0], du_db[0]


def implicit_jacobians(
    h_u: FloatArray, h_b: FloatArray, weight: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`implicit_jacobian` at N points at once: ``h_u`` (N, n, k), ``h_b`` (N, n, p),
    one weight.  Returns ``du_dm`` (N, k, n), ``du_db`` (N, k, p) and, per point, whether
    the unknowns are identifiable there (where not, the rows are NaN)."""
    root = np.linalg.cholesky(0.5 * (weight + weight.T)).T  # W = root^T root
    with np.errstate(all="ignore"):  # a non-finite sensitivity is refused just below
        a = root @ h_u
        norms = np.linalg.norm(a, axis=1)  # (N, k)
    ok = np.all(np.isfinite(a), axis=(1, 2)) & np.all(norms > 0, axis=1)
    safe = np.where(norms > 0, norms, 1.0)
    a = np.where(ok[:, None, None], a / safe[:, None, :], 0.0)  # unit columns: well conditioned
    with np.errstate(all="ignore"):
        ok &= np.linalg.cond(a) <= 1e12
    gain = np.full((h_u.shape[0], h_u.shape[2], h_u.shape[1]), np.nan)
    if ok.any():
        gain[ok] = (np.linalg.pinv(a[ok]) @ root) / safe[ok][:, :, None]
    with np.errstate(all="ignore"):  # NaN rows where not identifiable, by design
        du_db = -gain @ h_b
    return gain, du_db, ok
