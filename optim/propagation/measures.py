"""Error measures from a sensitivity matrix ``J`` (shape (k, n)) and the observations.

* :func:`worst_case` — the thesis's linear bound ``sum_i |J_qi| Delta_i`` (eq. 5.2.2 taken
  at the primitive observations, so correlated terms are not double counted);
* :func:`propagate_covariance` — the GUM law of propagation ``J Sigma J^T`` (JCGM 100 eq.
  13, JCGM 102 eq. 3), with the full covariance;
* :func:`coverage_factor` — normal or Student-t quantile for a coverage probability
  (JCGM 100 G.1, G.4), with :func:`welch_satterthwaite`'s effective degrees of freedom;
* :func:`budget` — per-observation contributions (an uncertainty budget).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray


def worst_case(jacobian: FloatArray, half_widths: FloatArray) -> FloatArray:
    """Worst-case linear error bound per estimate, shape (k,) (thesis eq. 5.2.2)."""
    return np.abs(jacobian) @ half_widths


def propagate_covariance(jacobian: FloatArray, covariance: FloatArray) -> FloatArray:
    """Covariance of the estimates, ``J Sigma J^T`` (JCGM 102 eq. 3), shape (k, k)."""
    out = jacobian @ covariance @ jacobian.T
    return 0.5 * (out + out.T)


def standard_uncertainty(covariance: FloatArray) -> FloatArray:
    """Standard uncertainties, the square roots of the diagonal, shape (k,)."""
    return np.sqrt(np.clip(np.diag(covariance), 0.0, None))


def correlation(covariance: FloatArray) -> FloatArray:
    """Correlation matrix ``r_ij = cov_ij / (u_i u_j)``; zero rows stay zero."""
    u = standard_uncertainty(covariance)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = covariance / np.outer(u, u)
    r[~np.isfinite(r)] = 0.0
    np.fill_diagonal(r, np.where(u > 0, 1.0, 0.0))
    return r


def coverage_factor(probability: float, dof: float = math.inf) -> float:
    """Coverage factor ``k_p``: ``Phi^-1((1 + p) / 2)`` of a normal output (JCGM 100
    G.1.3), or, with finite effective degrees of freedom, Student's ``t_p(nu)`` with
    ``nu`` truncated to the next lower integer (G.4.1, G.4.2)."""
    if not 0.0 < probability < 1.0:
        raise InvalidInput("coverage", "must lie strictly between 0 and 1")
    if math.isfinite(dof):
        return float(special.stdtrit(max(math.floor(dof), 1), 0.5 * (1.0 + probability)))
    return float(special.ndtri(0.5 * (1.0 + probability)))  # norm.ppf, without its overhead


def welch_satterthwaite(u_c: FloatArray, parts: FloatArray, dof: FloatArray) -> FloatArray:
    """Effective degrees of freedom ``nu_eff = u_c^4 / sum_i u_i^4 / nu_i`` (JCGM 100
    G.4.1, eq. G.2b) per estimate, from its uncertainty ``u_c`` (k,) and the parts
    ``u_i = |c_i| u(x_i)`` of independent inputs (k, n) with ``nu_i`` (n,; ``inf`` for type
    B, which adds nothing).  ``inf`` when every part is type B."""
    nu = np.asarray(dof, dtype=float)
    finite = np.isfinite(nu)
    if not finite.any():
        return np.full(np.shape(u_c), np.inf)
    denom = (np.asarray(parts)[:, finite] ** 4 / nu[finite]).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(denom > 0, np.asarray(u_c) ** 4 / denom, np.inf)
    return np.asarray(out, dtype=float)


@dataclass(frozen=True)
class Budget:
    """Per-observation contributions to each estimate's error.

    Attributes (each shape (k, n))
    ----------
    sensitivity : ``J`` itself.
    worst_case : ``|J_qi| Delta_i``; rows sum to the worst-case bound.
    standard : ``|J_qi| u_i``, the contribution ignoring correlations.
    variance_share : ``J_qi (Sigma J_q^T)_i / u_q^2``; rows sum to 1, correlated inputs
        may give negative shares.
    """

    sensitivity: FloatArray
    worst_case: FloatArray
    standard: FloatArray
    variance_share: FloatArray


def budget(jacobian: FloatArray, covariance: FloatArray, half_widths: FloatArray) -> Budget:
    """Uncertainty budget of every estimate over every primitive observation."""
    u_obs = standard_uncertainty(covariance)
    total = np.einsum("qi,ij,qj->q", jacobian, covariance, jacobian)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = jacobian * (jacobian @ covariance) / total[:, None]
    share[~np.isfinite(share)] = 0.0
    return Budget(
        sensitivity=jacobian,
        worst_case=np.abs(jacobian) * half_widths,
        standard=np.abs(jacobian) * u_obs,
        variance_share=share,
    )
