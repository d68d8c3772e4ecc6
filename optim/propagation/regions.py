"""Confidence regions of vector estimates (seed 002, Kotulski & Szczepanski 1992).

* :func:`confidence_ellipsoid` — the ellipse/ellipsoid of probability concentration
  ``x^T Sigma^-1 x = chi2_p(n)`` (seed 002 eqs. 9 and 28); radii ``sqrt(chi2_p(n) lambda_i)``
  along the covariance's eigenvectors.
* :func:`zonotope_ellipsoid` — the polygon/polyhedron method (seed 002 sections 2.2 and
  3.2): each independent error component ``i`` is replaced by a uniform one on
  ``[-kappa sigma_i, +kappa sigma_i]`` with ``kappa = sqrt(3) p^(1/n)``; the reachable set is
  the zonotope ``sum_i J_i [-kappa sigma_i, kappa sigma_i]`` whose second (inertia) moments
  give the ellipse/ellipsoid with the same principal axes and moments (seed 002 eqs. 12, 30,
  generalised to ``n`` dimensions: ``int x_k^2 dV = V_n r_k^2 prod(r) / (n + 2)``).

Correlated inputs are whitened first (``Sigma = F F^T``) so the components are independent.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy import spatial, special

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray, _psd_factor

_MAX_BRUTE_FORCE_GENERATORS = 12


@dataclass(frozen=True)
class Ellipsoid:
    """An ellipse/ellipsoid centred on the estimate.

    Attributes
    ----------
    radii : ndarray, shape (n,)
        Principal radii, largest first (output units).
    axes : ndarray, shape (n, n)
        Row ``i`` is the unit vector of the principal axis with radius ``radii[i]``.
    probability : float
        The probability ``p`` it is drawn for.
    quantile : float or None
        ``chi2_p(n)`` used (analytic method).
    kappa : float or None
        Multiplier of the standard deviations (polygon/polyhedron method).
    method : str
        ``"chi_square"`` or ``"zonotope"``.
    """

    radii: FloatArray
    axes: FloatArray
    probability: float
    quantile: float | None
    kappa: float | None
    method: str


def _check_probability(p: float) -> None:
    if not (0.0 < p < 1.0) or not math.isfinite(p):
        raise InvalidInput("probability", "must lie strictly between 0 and 1")


def principal_axes(matrix: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eigen-decomposition of a symmetric matrix, largest eigenvalue first.

    Each axis is signed so that its largest-magnitude component is positive, which makes the
    output deterministic.  Returns ``(eigenvalues (n,), axes (n, n) as rows)``.
    """
    w, v = np.linalg.eigh(0.5 * (matrix + matrix.T))
    order = np.argsort(w)[::-1]
    w, v = w[order], v[:, order]
    for j in range(v.shape[1]):
        if v[np.argmax(np.abs(v[:, j])), j] < 0:
            v[:, j] = -v[:, j]
    return np.clip(w, 0.0, None), v.T.copy()


def chi2_quantile(probability: float, dof: int) -> float:
    """``chi2_p(n)``: ``2 P^-1(n/2, p)`` with the regularised incomplete gamma function."""
    return float(2.0 * special.gammaincinv(0.5 * dof, probability))


def confidence_ellipsoid(
    covariance: FloatArray, probability: float, quantile: float | None = None
) -> Ellipsoid:
    """Ellipse/ellipsoid of probability concentration (seed 002 eqs. 9, 28).

    Parameters
    ----------
    covariance : ndarray, shape (n, n)
    probability : float
        ``p``, the probability that the error vector falls inside.
    quantile : float, optional
        Override of ``chi2_p(n)`` (the paper rounds: 2.26 for n = 2, 3.5 for n = 3).
    """
    _check_probability(probability)
    cov = np.asarray(covariance, dtype=float)
    n = cov.shape[0]
    q = chi2_quantile(probability, n) if quantile is None else float(quantile)
    if not q > 0 or not math.isfinite(q):
        raise InvalidInput("chi2_quantile", "must be a positive finite number")
    lam, axes = principal_axes(cov)
    return Ellipsoid(np.sqrt(q * lam), axes, probability, q, None, "chi_square")


@functools.lru_cache(maxsize=_MAX_BRUTE_FORCE_GENERATORS + 1)
def _sign_patterns(m: int) -> FloatArray:
    """Every vector of ``m`` signs, (2^m, m), in the order of ``itertools.product``."""
    bits = (np.arange(2**m)[:, None] >> np.arange(m - 1, -1, -1)) & 1
    signs = 2.0 * bits - 1.0
    signs.setflags(write=False)
    return signs


def zonotope_vertices(
    generators: FloatArray, brute_force_limit: int = _MAX_BRUTE_FORCE_GENERATORS
) -> FloatArray:
    """Candidate vertices of the zonotope ``sum_i g_i [-1, 1]`` (columns of ``generators``).

    Every vertex of the returned set's convex hull is a vertex of the zonotope.  With few
    generators all sign patterns are listed; otherwise each facet is found from a
    ``(d-1)``-subset of generators (its normal ``n``), and its vertices are
    ``sum_j sign(n . g_j) g_j`` plus the signed in-facet generators.
    """
    g = np.asarray(generators, dtype=float)
    d, m = g.shape
    if m <= brute_force_limit:
        return np.asarray(_sign_patterns(m) @ g.T, dtype=float)
    scale = np.linalg.norm(g, axis=0)
    points = []
    for subset in itertools.combinations(range(m), d - 1):
        sub = g[:, subset]
        _, sv, vt = np.linalg.svd(sub.T) if d > 1 else (None, np.zeros(0), np.eye(1))
        if d > 1 and (sv.size < d - 1 or sv[-1] < 1e-12 * sv[0]):
            continue
        normal = vt[-1]
        dots = normal @ g
        zero = np.abs(dots) <= 1e-10 * scale * np.linalg.norm(normal)
        if zero.sum() > _MAX_BRUTE_FORCE_GENERATORS:
            raise InvalidInput("jacobian", "too many coplanar error components for the zonotope")
        base = g[:, ~zero] @ np.sign(dots[~zero])
        inplane = g[:, zero]
        for s in itertools.product((-1.0, 1.0), repeat=inplane.shape[1]):
            p = base + inplane @ np.asarray(s)
            points.append(p)
            points.append(-p)
    return np.asarray(points, dtype=float)


def polytope_moments(vertices: FloatArray) -> tuple[float, FloatArray]:
    """Volume and second moment ``int x x^T dV`` of the convex hull of ``vertices``.

    The hull must contain the origin (a zonotope's centre): it is cut into simplices with
    the origin as apex, each with ``int x x^T = V / ((d+1)(d+2)) (sum v v^T + s s^T)``.
    """
    pts = np.asarray(vertices, dtype=float)
    d = pts.shape[1]
    if d == 1:
        half = float(np.abs(pts).max())
        return 2.0 * half, np.array([[2.0 * half**3 / 3.0]])
    try:
        hull = spatial.ConvexHull(pts)
    except spatial.QhullError as exc:
        raise InvalidInput("jacobian", "the error polytope is degenerate") from exc
    v = pts[hull.simplices]  # (facets, d, d) facet vertices; apex at the origin
    vol = np.abs(np.linalg.det(v)) / math.factorial(d)
    s = v.sum(axis=1)
    w = vol / ((d + 1) * (d + 2))
    moment = np.einsum("f,fki,fkj->ij", w, v, v) + np.einsum("f,fi,fj->ij", w, s, s)
    volume = float(vol.sum())
    return volume, moment


def _unit_ball_volume(n: int) -> float:
    return math.pi ** (n / 2.0) / math.gamma(n / 2.0 + 1.0)


def moment_matched_radii(volume_moments: FloatArray) -> FloatArray:
    """Radii of the uniform ellipsoid whose principal second moments equal ``J_k``.

    Solves ``J_k = V_n r_k^2 P / (n + 2)``, ``P = prod(r)`` (seed 002 eqs. 12 and 30).
    """
    j = np.asarray(volume_moments, dtype=float)
    n = j.size
    if np.any(j <= 0):
        raise InvalidInput("jacobian", "the error polytope has no volume")
    vn = _unit_ball_volume(n)
    log_p = (n * math.log(n + 2.0) + np.log(j).sum() - n * math.log(vn)) / (n + 2.0)
    return np.asarray(np.sqrt((n + 2.0) * j / (vn * math.exp(log_p))), dtype=float)


def zonotope_ellipsoid(
    jacobian: FloatArray,
    covariance: FloatArray,
    probability: float,
    kappa: float | None = None,
) -> Ellipsoid:
    """Ellipse/ellipsoid of the polygon/polyhedron method (seed 002 sections 2.2, 3.2).

    Parameters
    ----------
    jacobian : ndarray, shape (n, m)
        Sensitivities of the ``n`` outputs to ``m`` error components.
    covariance : ndarray, shape (m, m)
        Covariance of the error components (diagonal for independent joints/readings).
    probability : float
        ``p``; sets ``kappa = sqrt(3) p^(1/r)``, ``r`` the dimension of the polytope.
    kappa : float, optional
        Override of the multiplier (the paper rounds: 1.43 for n = 2, 1.525 for n = 3).
    """
    _check_probability(probability)
    jac = np.asarray(jacobian, dtype=float)
    n = jac.shape[0]
    gens = jac @ _psd_factor(np.asarray(covariance, dtype=float))
    gens = gens[:, np.linalg.norm(gens, axis=0) > 1e-300]
    # Work in the span of the generators: a flat polytope has no volume in R^n.
    u, sv, _ = np.linalg.svd(gens, full_matrices=True) if gens.size else (np.eye(n), [], None)
    rank = int(np.sum(np.asarray(sv) > 1e-12 * (sv[0] if len(sv) else 1.0)))
    k = math.sqrt(3.0) * probability ** (1.0 / max(rank, 1)) if kappa is None else float(kappa)
    if not k > 0 or not math.isfinite(k):
        raise InvalidInput("kappa", "must be a positive finite number")
    radii = np.zeros(n)
    axes = np.eye(n)
    if rank > 0:
        basis = u[:, :rank]
        local = basis.T @ gens * k
        _, moment = polytope_moments(zonotope_vertices(local))
        jk, local_axes = principal_axes(moment)
        r = moment_matched_radii(jk)
        radii[:rank] = r
        axes[:rank] = local_axes @ basis.T
        if rank < n:
            axes[rank:] = u[:, rank:].T
    order = np.argsort(radii)[::-1]
    return Ellipsoid(radii[order], axes[order], probability, None, k, "zonotope")
