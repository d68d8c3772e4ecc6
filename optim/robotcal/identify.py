"""Identification of an arm's parameters from measured points, with the statistics a
geodesist reads.

* **Weighting**: each point's covariance ``C_i`` (3 x 3, mm^2) whitens its residual,
  ``L_i^T L_i = C_i^-1``.
* **Identifiable set**: the whitened Jacobian's columns, each scaled to unit length, are
  ordered by a column-pivoted QR (Golub & Van Loan 5.4.1); a column whose ``|R_kk|`` falls
  below ``rank_tolerance |R_11|`` is not identified (held at its nominal value), and its
  column is written as the combination of the kept ones it cannot be told from,
  ``R_11^-1 R_12`` (FIGAROH's base-parameter rule).  A parameter with a prior is always
  estimated: its prior is an observation that makes it determinate.
* **Estimate**: Gauss-Newton with step halving on the kept parameters (and priors as
  pseudo-observations ``(p_k - p_k0) / sigma_k``).
* **Statistics**: the variance factor ``s0^2 = v^T P v / f`` with ``f = 3N + n_prior - u``
  and the global test ``v^T P v <= chi^2_{1-alpha}(f)``; the parameters' covariance
  ``Q = (J^T P J)^-1``, scaled by ``s0^2`` when the test fails (said in the answer).
  Redundancy numbers ``r_i = 1 - (J Q J^T P)_ii``, Baarda's w-test per coordinate
  ``w_i = v_i / (sigma_i sqrt(r_i))`` and, per pose, the externally studentized test
  ``F_p = (T_p / 3) / ((Omega - T_p) / (f - 3))`` with ``T_p = v_p^T Q_vv,p^-1 v_p``, which
  follows F(3, f - 3) without a blunder whatever the variance factor (Pope's tau idea, one
  pose at a time); data snooping removes the worst pose above ``F_{1-alpha0}(3, f - 3)``
  and identifies again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, optimize, stats

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.robotcal.model import ArmModel

#: ``|R_kk| / |R_11|`` below this is an exact dependence (named "inseparable"); up to the
#: rank tolerance a near one.
EXACT = 1e-9


@dataclass(frozen=True)
class Dependence:
    """A parameter that is not identified, and the kept ones it moves like."""

    name: str
    ratio: float  # |R_kk| / |R_11|: 0 = exactly dependent
    combination: dict[str, float]  # a unit change of ``name`` acts as these changes

    @property
    def exact(self) -> bool:
        return self.ratio < EXACT


@dataclass(frozen=True)
class Identifiability:
    kept: tuple[str, ...]
    dependent: tuple[Dependence, ...]
    condition_number: float  # of the kept set's scaled, whitened Jacobian
    rank_tolerance: float


@dataclass(frozen=True)
class Fit:
    """An identification: parameters (internal units), their covariance over ``kept``,
    residuals and the statistics of the module docstring."""

    model: ArmModel
    p: np.ndarray
    identifiability: Identifiability
    covariance: np.ndarray  # (u, u), scaled when the global test failed
    residuals: np.ndarray  # (N, 3) measured - model, mm
    omega: float
    dof: int
    variance_factor: float
    chi2_quantile: float
    test_passed: bool
    scaled: bool
    redundancy: np.ndarray  # (N, 3)
    w: np.ndarray  # (N, 3)
    pose_f: np.ndarray  # (N,) F_p per row
    f_quantile: float
    iterations: int  # Jacobian evaluations of the Levenberg-Marquardt solve
    converged: bool
    rows: np.ndarray  # the rows of the input used (snooping removes some)
    rejected: list[dict] = field(default_factory=list)

    def std(self) -> dict[str, float]:
        d = np.sqrt(np.diag(self.covariance))
        return dict(zip(self.identifiability.kept, d, strict=True))


def whiteners(cov: np.ndarray) -> np.ndarray:
    """``L_i`` with ``L_i^T L_i = C_i^-1`` for each point covariance (N, 3, 3)."""
    chol = np.linalg.cholesky(cov)  # C = G G^T  ->  L = G^-1
    return np.linalg.inv(chol)


def _whiten(l_mat: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Stacked whitening of rows (3N, ...) by the per-point ``L_i``."""
    n = l_mat.shape[0]
    shaped = x.reshape(n, 3, -1)
    return np.einsum("nij,njk->nik", l_mat, shaped).reshape(x.shape)


def choose_identifiable(
    jw: np.ndarray,
    names: Sequence[str],
    candidates: Sequence[str],
    tolerance: float,
    always: Sequence[str] = (),
) -> Identifiability:
    """The identifiable subset of ``candidates`` (module docstring), with the dependence of
    each one left out and the kept set's condition number."""
    index = {n: i for i, n in enumerate(names)}
    cols = [index[c] for c in candidates]
    a = jw[:, cols]
    scale = np.linalg.norm(a, axis=0)
    zero = scale <= 1e-300
    scale[zero] = 1.0
    _, r, piv = linalg.qr(a / scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    ratio = np.zeros(len(cols))
    ratio[: diag.size] = diag / (diag[0] if diag.size and diag[0] > 0 else 1.0)
    keep_pos = [i for i in range(len(cols)) if ratio[i] > tolerance and not zero[piv[i]]]
    kept_set = {candidates[piv[i]] for i in keep_pos} | {c for c in always if c in candidates}
    kept = [c for c in candidates if c in kept_set]
    kept_idx = [candidates.index(c) for c in kept]
    deps = []
    a_kept = a[:, kept_idx] / scale[kept_idx]
    out_pos = [i for i in range(len(cols)) if candidates[piv[i]] not in kept_set]
    coefs = np.zeros((len(kept), 0))
    if out_pos and kept:  # every left-out column on the kept ones, in one solve
        rhs = a[:, [piv[i] for i in out_pos]] / scale[[piv[i] for i in out_pos]]
        coefs, *_ = np.linalg.lstsq(a_kept, rhs, rcond=None)
    for n_out, i in enumerate(out_pos):
        name = candidates[piv[i]]
        coef = coefs[:, n_out] if kept else np.zeros(0)
        combo = {
            kept[k]: float(coef[k] * scale[piv[i]] / scale[kept_idx[k]])
            for k in np.argsort(-np.abs(coef))
            if abs(coef[k]) > 1e-3 * max(np.abs(coef).max(initial=0.0), 1e-300)
        }
        deps.append(Dependence(name, 0.0 if zero[piv[i]] else float(ratio[i]), combo))
    sv = np.linalg.svd(a_kept, compute_uv=False) if kept else np.array([1.0])
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    return Identifiability(tuple(kept), tuple(deps), cond, tolerance)


@dataclass(frozen=True)
class Data:
    """The readings identified from: joint values (N, n, rad), target index (N), points
    (N, 3, mm), covariances (N, 3, 3, mm^2) and the pose name of each row."""

    q: np.ndarray
    target: np.ndarray
    xyz: np.ndarray
    cov: np.ndarray
    pose: tuple[str, ...]

    def subset(self, rows: np.ndarray) -> Data:
        return Data(
            self.q[rows],
            self.target[rows],
            self.xyz[rows],
            self.cov[rows],
            tuple(self.pose[i] for i in rows),
        )


def _prior_rows(
    model: ArmModel, kept: Sequence[str], prior: Mapping[str, float], p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    rows, rhs = [], []
    for name, sigma in prior.items():
        if name not in kept:
            continue
        k = kept.index(name)
        row = np.zeros(len(kept))
        row[k] = 1.0 / sigma
        rows.append(row)
        rhs.append(-(p[model.index[name]] - model.nominal[model.index[name]]) / sigma)
    return np.array(rows).reshape(-1, len(kept)), np.array(rhs)


def fit(
    model: ArmModel,
    data: Data,
    candidates: Sequence[str],
    *,
    rank_tolerance: float = 1e-4,
    prior: Mapping[str, float] | None = None,
    alpha_global: float = 0.05,
    alpha0: float = 0.001,
    max_iterations: int = 50,
    start: np.ndarray | None = None,
    identifiability: Identifiability | None = None,
) -> Fit:
    """Identify ``candidates`` from ``data`` (one pass, no snooping); from ``start`` with
    the identifiable set ``identifiability`` when given (a refit after snooping keeps the
    set it began with)."""
    prior = dict(prior or {})
    for name, sigma in prior.items():
        if name not in model.index:
            raise InvalidInput(
                f"prior_std.{name}", f"unknown parameter; known: {list(model.names)}"
            )
        if not (np.isfinite(sigma) and sigma > 0):
            raise InvalidInput(f"prior_std.{name}", "must be a positive standard deviation")
        if name not in candidates:
            raise InvalidInput(f"prior_std.{name}", "is not among the parameters identified")
    n = len(data.pose)
    l_mat = whiteners(data.cov)
    p = model.nominal.copy() if start is None else start.copy()
    jw = _whiten(l_mat, model.jacobian(data.q, data.target, p))
    ident = identifiability or choose_identifiable(
        jw, model.names, candidates, rank_tolerance, list(prior)
    )
    kept = list(ident.kept)
    cols = [model.index[c] for c in kept]
    if not kept:
        raise InvalidInput("parameters", "none of the parameters asked for moves a measured point")
    if 3 * n + len(prior) <= len(kept):
        raise InvalidInput(
            "poses_csv",
            f"{n} measured points give {3 * n} coordinates, too few for the {len(kept)} "
            "identifiable parameters: measure more poses (or identify fewer parameters)",
        )

    def cost(p_: np.ndarray) -> tuple[float, np.ndarray]:
        v = (data.xyz - model.points(data.q, data.target, p_)).ravel()
        vw = _whiten(l_mat, v[:, None]).ravel()
        _, pr = _prior_rows(model, kept, prior, p_)
        return float(vw @ vw + pr @ pr), vw

    x0 = p[cols].copy()

    def residual(x: np.ndarray) -> np.ndarray:
        budget.check("robot identification", "poses_csv")
        trial = p.copy()
        trial[cols] = x
        v = (data.xyz - model.points(data.q, data.target, trial)).ravel()
        _, pr = _prior_rows(model, kept, prior, trial)
        return np.concatenate([-_whiten(l_mat, v[:, None]).ravel(), -pr])

    def jacobian(x: np.ndarray) -> np.ndarray:
        trial = p.copy()
        trial[cols] = x
        jk_ = _whiten(l_mat, model.jacobian(data.q, data.target, trial))[:, cols]
        pr_a_, _ = _prior_rows(model, kept, prior, trial)
        return np.vstack([jk_, pr_a_])

    # Levenberg-Marquardt (MINPACK) with the columns scaled by the Jacobian's norms: a
    # nearly dependent set (a full compliance matrix) converges where plain Gauss-Newton
    # crawls
    solution = optimize.least_squares(
        residual,
        x0,
        jac=jacobian,
        method="lm" if 3 * n + len(prior) >= len(kept) else "trf",
        x_scale="jac",
        ftol=1e-9,
        xtol=1e-9,
        gtol=1e-9,
        max_nfev=100 * max_iterations,
    )
    p[cols] = solution.x
    it = int(solution.njev if solution.njev is not None else solution.nfev)
    converged = bool(solution.status > 0)
    omega, vw = cost(p)
    jw = _whiten(l_mat, model.jacobian(data.q, data.target, p))
    jk = jw[:, cols]
    pr_a, _ = _prior_rows(model, kept, prior, p)
    normal = jk.T @ jk + pr_a.T @ pr_a
    q_xx = np.linalg.pinv(normal, rcond=1e-15, hermitian=True)
    dof = 3 * n + pr_a.shape[0] - len(kept)
    s0sq = omega / dof if dof > 0 else float("nan")
    quant = float(stats.chi2.ppf(1 - alpha_global, dof)) if dof > 0 else float("nan")
    passed = bool(dof > 0 and omega <= quant)
    hat = np.einsum("ij,jk,ik->i", jk, q_xx, jk)
    red = np.clip(1.0 - hat, 0.0, 1.0).reshape(n, 3)
    w = np.where(red > 1e-12, vw.reshape(n, 3) / np.sqrt(np.maximum(red, 1e-300)), 0.0)
    pose_f = np.zeros(n)
    fq = float(stats.f.ppf(1 - alpha0, 3, dof - 3)) if dof > 3 else float("inf")
    for i in range(n):
        ji = jk[3 * i : 3 * i + 3]
        qvv = np.eye(3) - ji @ q_xx @ ji.T
        vi = vw[3 * i : 3 * i + 3]
        try:
            t_p = float(vi @ np.linalg.solve(qvv, vi))
        except np.linalg.LinAlgError:
            t_p = 0.0
        rest = (omega - t_p) / (dof - 3) if dof > 3 else float("nan")
        pose_f[i] = (t_p / 3) / rest if rest and rest > 0 else 0.0
    scaled = not passed and dof > 0
    cov = q_xx * (s0sq if scaled else 1.0)
    residuals = data.xyz - model.points(data.q, data.target, p)
    return Fit(
        model,
        p,
        ident,
        cov,
        residuals,
        omega,
        dof,
        s0sq,
        quant,
        passed,
        scaled,
        red,
        w,
        pose_f,
        fq,
        it,
        converged,
        np.arange(n),
    )


def fit_with_snooping(
    model: ArmModel,
    data: Data,
    candidates: Sequence[str],
    *,
    snooping: bool = True,
    max_rejected: int | None = None,
    **options: object,
) -> Fit:
    """:func:`fit`, then data snooping over poses: the pose with the largest ``F_p`` above
    its quantile is removed (all its rows) and the identification runs again, until none
    is above it or ``max_rejected`` poses are out (default: 5 % of the poses)."""
    rows = np.arange(len(data.pose))
    poses = list(dict.fromkeys(data.pose))
    limit = max(1, int(0.05 * len(poses))) if max_rejected is None else max_rejected
    rejected: list[dict] = []
    first: Fit | None = None
    result: Fit | None = None
    while True:  # each refit from the last solution, with the first pass's identifiable set
        sub = data.subset(rows)
        result = fit(
            model,
            sub,
            candidates,
            start=None if result is None else result.p,
            identifiability=None if first is None else first.identifiability,
            **options,  # type: ignore[arg-type]
        )
        first = first or result
        if not snooping or len(rejected) >= limit:
            break
        worst = int(np.argmax(result.pose_f))
        if result.pose_f[worst] <= result.f_quantile:
            break
        name = sub.pose[worst]
        rejected.append(
            {
                "pose": name,
                "F": float(result.pose_f[worst]),
                "quantile": result.f_quantile,
                "residual_mm": result.residuals[worst].tolist(),
            }
        )
        rows = np.array([r for r in rows if data.pose[r] != name])
        if len(rows) * 3 <= len(candidates) + 3:
            break
    return Fit(**{**result.__dict__, "rows": rows, "rejected": rejected})
