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

from optim.errors import InvalidInput
from optim.propagation.observations import FloatArray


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
    root = np.linalg.cholesky(0.5 * (weight + weight.T)).T  # W = root^T root
    a = root @ h_u
    norms = np.linalg.norm(a, axis=0)
    if not np.all(np.isfinite(a)) or np.any(norms == 0):
        raise InvalidInput("setup", "the unknowns are not identifiable at this geometry")
    a = a / norms  # unit columns: the same estimate, a well-conditioned system
    if np.linalg.cond(a) > 1e12:
        raise InvalidInput("setup", "the unknowns are not identifiable at this geometry")
    gain = (np.linalg.pinv(a) @ root) / norms[:, None]
    return gain, -gain @ h_b
