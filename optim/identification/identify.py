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

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput, SolverError
from caldoe.optim.identification.model import CalibrationModel, is_angle
from caldoe.optim.identification.whitening import SharedCovariance, whitener
from caldoe.optim.propagation.observations import FloatArray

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
    active_bounds: tuple[str, ...] = ()  # parameters held at a bound of ``bounds``

    @property
    def std(self) -> FloatArray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))


def identify(
    model: CalibrationModel,
    joints: FloatArray,
    measured: FloatArray,
    covariance: FloatArray | SharedCovariance,
    *,
    start: FloatArray | None = None,
    max_iter: int = 50,
    tol: float = 1e-12,
    bounds: FloatArray | None = None,
    prior_covariance: FloatArray | None = None,
) -> Identification:
    """Weighted least squares of ``model.identify`` from measured tool points (N, 3).

    ``bounds`` (k, 2; mm and rad, ``-inf``/``inf`` where free) keep the parameters within
    tolerances, and ``prior_covariance`` (k, k) adds the prior ``N(nominal, P)`` (Tikhonov
    regularization: the parameters a prior holds need no base set).  Either makes each
    Gauss-Newton step the QP of :func:`bounded_step`, solved by OSQP; the answer names the
    parameters that end at a bound, and their uncertainty is 0 (they are not estimated).
    Without them, each step is the plain least-squares step.
    """
    qs = np.atleast_2d(np.asarray(joints, dtype=float))
    y = np.asarray(measured, dtype=float).reshape(-1)
    n = qs.shape[0]
    winv = whitener(covariance, n)
    names = list(model.identify)
    k = len(names)
    theta = model.nominal.copy() if start is None else np.asarray(start, dtype=float).copy()
    jac = model.jacobians(qs, theta).reshape(3 * n, -1)
    ident = identifiability(winv @ jac, names)
    constrained = bounds is not None or prior_covariance is not None
    lo, hi, prior_info = _constraints(k, bounds, prior_covariance)
    if bounds is not None:
        theta = np.clip(theta, lo, hi)
    base = list(range(k)) if prior_covariance is not None else [names.index(b) for b in ident.base]
    mean = model.nominal
    status, it = "not_converged", 0
    active = np.zeros(k, dtype=bool)
    while it < max_iter:
        budget.check("the Gauss-Newton identification", "poses")
        it += 1
        r = winv @ (model.positions(qs, theta).reshape(-1) - y)
        jw = winv @ model.jacobians(qs, theta).reshape(3 * n, -1)[:, base]
        if constrained:
            sub = np.ix_(base, base)
            step, active_base = bounded_step(
                jw,
                r,
                theta[base],
                lo[base],
                hi[base],
                prior_info[sub],
                mean[base],
                column_scales([names[i] for i in base]),
            )
            active[:] = False
            active[np.array(base)[active_base]] = True
        else:
            step, *_ = np.linalg.lstsq(jw, -r, rcond=None)
        theta[base] += step
        if np.all(np.abs(step) <= tol * np.maximum(1.0, np.abs(theta[base]))):
            status = (
                "identified"
                if ident.rank == len(names) or prior_covariance is not None
                else "rank_deficient"
            )
            break
    res = model.positions(qs, theta).reshape(-1) - y
    jw = winv @ model.jacobians(qs, theta).reshape(3 * n, -1)
    free = [i for i in base if not active[i]]
    cov = np.zeros((k, k))
    if free:
        info = jw[:, free].T @ jw[:, free] + prior_info[np.ix_(free, free)]
        cov[np.ix_(free, free)] = np.linalg.inv(info)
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
        tuple(names[i] for i in np.flatnonzero(active)),
    )


def _constraints(
    k: int, bounds: FloatArray | None, prior_covariance: FloatArray | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Lower and upper bounds (k,) and the prior's information ``P^-1`` (k, k)."""
    lo, hi = np.full(k, -np.inf), np.full(k, np.inf)
    if bounds is not None:
        b = np.asarray(bounds, dtype=float)
        if b.shape != (k, 2) or np.any(b[:, 0] > b[:, 1]):
            raise InvalidInput("bounds", f"needs {k} pairs [low, high] with low <= high")
        lo, hi = b[:, 0], b[:, 1]
    info = np.zeros((k, k))
    if prior_covariance is not None:
        p = np.asarray(prior_covariance, dtype=float)
        if p.shape != (k, k) or not np.allclose(p, p.T):
            raise InvalidInput("prior", f"needs a symmetric {k}x{k} covariance")
        try:
            np.linalg.cholesky(p)  # positive definite, or refused
            info = np.linalg.inv(p)
        except np.linalg.LinAlgError as exc:
            raise InvalidInput("prior", "the prior covariance must be positive definite") from exc
    return lo, hi, info


def bounded_step(
    jw: FloatArray,
    r: FloatArray,
    theta: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    prior_info: FloatArray,
    mean: FloatArray,
    scale: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """One Gauss-Newton step with bounds and a prior, as a QP solved by OSQP:

    ``min_d 1/2 |Jw d + r|^2 + 1/2 (theta + d - mean)^T P^-1 (theta + d - mean)``
    subject to ``lo <= theta + d <= hi``, in variables scaled by ``scale`` (mm per unit).

    Returns the step and which parameters end on a bound.
    """
    import osqp
    import scipy.sparse as sp

    s = np.asarray(scale, dtype=float)
    js = jw / s  # d = z / s
    h = js.T @ js + prior_info / np.outer(s, s)
    g = js.T @ r + (prior_info @ (theta - mean)) / s
    lower = np.where(np.isfinite(lo), (lo - theta) * s, -np.inf)
    upper = np.where(np.isfinite(hi), (hi - theta) * s, np.inf)
    if not (np.isfinite(lower).any() or np.isfinite(upper).any()):  # a prior alone
        # the minimum-norm step: a combination that neither the data nor a prior fixes
        # (parameters that depend on each other) is not moved, instead of a singular solve
        step = np.linalg.lstsq(h, -g, rcond=None)[0]
        return step / s, np.zeros(len(g), dtype=bool)
    solver = osqp.OSQP()
    solver.setup(
        sp.csc_matrix(np.triu(h)),
        g,
        sp.identity(len(g), format="csc"),
        lower,
        upper,
        eps_abs=1e-10,
        eps_rel=1e-10,
        max_iter=50_000,
        polishing=False,  # its polish prints to stdout; the exact one is below
        verbose=False,
    )
    out = solver.solve(raise_error=False)  # a failure is reported below, with its status
    if out.x is None or out.info.status not in ("solved", "solved inaccurate"):
        raise SolverError(f"the bounded Gauss-Newton step failed in OSQP: {out.info.status}")
    z = np.clip(np.asarray(out.x, dtype=float), lower, upper)
    span = 1e-7 * np.maximum(1.0, np.abs(z))
    at_low = np.isfinite(lower) & (z - lower <= span)
    on_bound = at_low | (np.isfinite(upper) & (upper - z <= span))
    # Polish: the active set's equality-constrained problem solved exactly, kept when its
    # KKT conditions hold (inside the other bounds; multipliers of the right sign)
    exact = np.where(at_low, lower, np.where(on_bound, upper, 0.0))
    free = ~on_bound
    if free.any():
        rhs = -g[free] - h[np.ix_(free, on_bound)] @ exact[on_bound]
        exact[free] = np.linalg.solve(h[np.ix_(free, free)], rhs)
    grad = h @ exact + g  # = multipliers on the active bounds
    inside = np.all(exact[free] >= lower[free] - 1e-12) and np.all(
        exact[free] <= upper[free] + 1e-12
    )
    signs = np.all(grad[at_low] >= -1e-9 * max(1.0, np.abs(g).max())) and np.all(
        grad[on_bound & ~at_low] <= 1e-9 * max(1.0, np.abs(g).max())
    )
    if inside and signs:
        z = exact
    return z / s, on_bound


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
