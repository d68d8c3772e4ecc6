"""The continuous relaxation of pose design, with a certified bound.

Choosing ``N`` poses from a pool of ``K`` relaxes to weights on the capped simplex
``0 <= w_i <= 1, sum w = N``; every exact design is one of its points, so the relaxed
optimum bounds what any ``N`` poses of the pool can reach.  Each pose's information has
low rank (``M_i = L_i L_i^T``, ``L_i`` of ``k x 3``: one tool point), which the methods here
use throughout.

D- and A-optimality (concave ``f(w) = log det M(w)`` and ``-trace(W M(w)^-1)``):

1. The multiplicative algorithm on the capped simplex (Silvey, Titterington and Torsney
   1978; Yu 2010 for the exponents): ``w_i <- min(1, t w_i g_i^rho)`` with ``g = grad f``,
   ``rho = 1`` for D and ``1/2`` for A, ``t`` chosen so the weights sum to ``N``.  It finds
   the support cheaply but converges slowly near the optimum.
2. Newton's method with a logarithmic barrier on that support (a few hundred poses), with
   column generation: poses outside the support whose gradient exceeds the KKT threshold
   join it, until the certificate below closes.

The bound is certified, whatever the iterate: with ``S`` the sum of the ``N`` largest
gradient entries (the best vertex of the capped simplex for the linearised criterion),

* D: ``log det M* <= f(w) + k log(S / k)``  (concavity of log det at ``alpha M(w)``, best
  ``alpha = S / k``; on the plain simplex this is the Kiefer-Wolfowitz equivalence bound);
* A: ``-trace(W M*^-1) <= -T^2 / S`` with ``T = trace(W M(w)^-1)`` (the same argument).

E-optimality (``lambda_min``, not smooth) and designs with extra constraints stay with a
conic solver through cvxpy; a solver that fails is followed by the next installed one.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.linalg as sl

from caldoe.optim.errors import SolverError
from caldoe.optim.propagation.observations import FloatArray

FIRST_ORDER = "multiplicative+newton"
#: Conic solvers tried in turn for the E-criterion (and when the first-order method fails).
CONIC_SOLVERS = ("CLARABEL", "SCS")


@dataclass(frozen=True)
class Relaxation:
    weights: FloatArray
    bound: float  # an upper bound of the criterion over exact designs (value's sense)
    solver: str
    status: str
    value: float = float("nan")  # the criterion at ``weights`` (<= bound)
    iterations: int = 0
    failures: tuple[str, ...] = ()  # solvers tried before this one, and why they failed


def capped_scale(v: FloatArray, n: int) -> FloatArray:
    """``min(1, t v)`` with ``t`` such that the entries sum to ``n`` (``v >= 0``, more than
    ``n`` of them positive): the capped simplex's water level."""
    s = np.sort(v)[::-1]
    tail = np.cumsum(s[::-1])[::-1]  # tail[m] = sum of s[m:]
    m = np.arange(n)
    t = (n - m) / np.maximum(tail[:n], 1e-300)
    ok = (t * s[:n] <= 1.0 + 1e-12) & ((m == 0) | (t * s[np.maximum(m - 1, 0)] >= 1.0 - 1e-12))
    # Where round-off leaves no level consistent, the closest one is taken.
    j = int(np.flatnonzero(ok)[0]) if ok.any() else int(np.argmin(np.abs(t * s[:n] - 1.0)))
    return np.minimum(1.0, t[j] * v)


class _Criterion:
    """D or A criterion of ``M(w) = sum w_i L_i L_i^T`` with gradient and Hessian on a subset.

    ``columns`` is ``(k, K r)``: pose ``i``'s factor in columns ``i r .. i r + r``.
    """

    def __init__(self, factors: FloatArray, criterion: str, weight: FloatArray) -> None:
        self.K, self.k, self.r = factors.shape
        self.criterion = criterion
        self.columns = np.ascontiguousarray(
            np.transpose(factors, (1, 0, 2)).reshape(self.k, self.K * self.r)
        )
        self.root_weight = np.sqrt(weight)

    def _cols(self, idx: FloatArray | None) -> FloatArray:
        if idx is None:
            return self.columns
        return self.columns.reshape(self.k, self.K, self.r)[:, idx, :].reshape(self.k, -1)

    def __call__(self, w: FloatArray, idx: FloatArray | None = None, hessian: bool = False):
        """``f, grad`` (and ``H``) at weights ``w`` on poses ``idx`` (all when None)."""
        r = self.r
        cols = self._cols(idx)
        m = (cols * np.repeat(w, r)) @ cols.T
        chol = np.linalg.cholesky(m)  # LinAlgError when M(w) is singular
        cinv = sl.solve_triangular(chol, np.eye(self.k), lower=True, check_finite=False)
        b = cinv @ cols  # C^-1 L: tr(M^-1 M_i) = |B_i|^2
        s = b.shape[1] // r
        if self.criterion == "D":
            f = 2.0 * float(np.log(np.diag(chol)).sum())
            grad = (b * b).sum(0).reshape(s, r).sum(1)
            if not hessian:
                return f, grad
            g = (b.T @ b).reshape(s, r, s, r)  # H_ij = -|L_i^T M^-1 L_j|_F^2
            return f, grad, -np.einsum("iajb,iajb->ij", g, g)
        e = self.root_weight[:, None] * (cinv.T @ b)  # W^1/2 M^-1 L
        f = -float(np.sum((cinv * self.root_weight[None, :]) ** 2))
        grad = (e * e).sum(0).reshape(s, r).sum(1)
        if not hessian:
            return f, grad
        p = (b.T @ b).reshape(s, r, s, r)
        q = (e.T @ e).reshape(s, r, s, r)  # H_ij = -2 tr(W M^-1 M_i M^-1 M_j M^-1)
        return f, grad, -2.0 * np.einsum("iajb,iajb->ij", p, q)


def certified_bound(f: float, grad: FloatArray, w: FloatArray, n: int, criterion: str) -> float:
    """An upper bound of the criterion over the capped simplex from any feasible ``w``
    (module docstring)."""
    top = float(np.sum(np.partition(grad, grad.size - n)[-n:]))
    if criterion == "D":
        k = float(grad @ w)  # = trace(M^-1 M) = k
        return f + k * np.log(top / k)
    return -(f * f) / top


def _interior(w: FloatArray, n: int, lo: float) -> FloatArray:
    """``w`` moved strictly inside the capped simplex, keeping the sum ``n``."""
    w = np.clip(w, lo, 1.0 - lo)
    for _ in range(50):
        diff = n - w.sum()
        if abs(diff) < 1e-12 * n:
            break
        room = (1.0 - lo - w) if diff > 0 else (w - lo)
        w = w + diff * room / room.sum()
    return w


def _barrier_newton(
    crit: _Criterion, idx: FloatArray, w0: FloatArray, n: int, gap: float, tol: float
) -> tuple[FloatArray, float, int]:
    """Maximise ``f(w)`` over the capped simplex restricted to poses ``idx``: Newton's
    method on ``f + mu sum(log w + log(1 - w))`` with ``sum w = n``, ``mu`` cut tenfold each
    time the iterate is near the central path, until ``2 s mu`` (the barrier's duality gap)
    is a tenth of ``tol``.  Returns the weights, the KKT threshold of the gradient and the
    Newton steps taken."""
    s = idx.size
    w = _interior(w0, n, 1e-6)
    mu = max(gap, tol) / (2.0 * s)
    steps, threshold = 0, 0.0

    def merit(v: FloatArray) -> float:
        try:
            return crit(v, idx)[0] + mu * float(np.sum(np.log(v) + np.log1p(-v)))
        except np.linalg.LinAlgError:
            return -np.inf

    ones = np.ones(s)
    while True:
        for _ in range(30):
            steps += 1
            _, g, h = crit(w, idx, hessian=True)
            gb = g + mu * (1.0 / w - 1.0 / (1.0 - w))
            a = -h + np.diag(mu * (1.0 / w**2 + 1.0 / (1.0 - w) ** 2))
            factor = sl.cho_factor(a, check_finite=False)
            x1 = sl.cho_solve(factor, gb, check_finite=False)
            x2 = sl.cho_solve(factor, ones, check_finite=False)
            nu = -x1.sum() / x2.sum()  # multiplier of sum w = n
            threshold = -nu
            dw = x1 + nu * x2
            decrement = float(dw @ gb)
            if decrement < 0.1 * mu:
                break
            t = 1.0
            if (dw < 0).any():
                t = min(t, 0.99 * float(np.min(-w[dw < 0] / dw[dw < 0])))
            if (dw > 0).any():
                t = min(t, 0.99 * float(np.min((1.0 - w[dw > 0]) / dw[dw > 0])))
            here = merit(w)
            while merit(w + t * dw) < here + 0.25 * t * decrement and t > 1e-12:
                t *= 0.5
            w = w + t * dw
        if 2.0 * s * mu < 0.1 * tol:
            return w, threshold, steps
        mu *= 0.1


def relax_first_order(
    factors: FloatArray,
    n: int,
    criterion: str,
    *,
    weight: FloatArray | None = None,
    rtol: float = 1e-4,
    max_support: int = 900,
    deadline: float | None = None,
) -> Relaxation:
    """The D- or A-optimal relaxation by the module's method, to a certified gap of
    ``rtol * max(1, |f|)``.

    ``factors`` (K, k, r): ``M_i = L_i L_i^T``; ``weight`` (k,) the A-criterion's diagonal
    ``W`` (``trace(W M^-1)``).  Stops early, with status ``time_limit`` and the bound
    reached so far, at ``deadline`` (``time.monotonic()``) or when the support would grow
    beyond ``max_support``  (status ``support_limit``).  The bound is valid in every case.
    """
    if criterion not in ("D", "A"):
        raise ValueError("the first-order relaxation is for D and A")
    K, k, _ = factors.shape
    crit = _Criterion(factors, criterion, np.ones(k) if weight is None else weight)
    rho = 1.0 if criterion == "D" else 0.5
    w = np.full(K, n / K)
    try:
        f, g = crit(w)
    except np.linalg.LinAlgError as exc:
        raise SolverError("the pool's total information is singular") from exc
    best = (w, f, certified_bound(f, g, w, n, criterion))

    def done() -> bool:
        return best[2] - best[1] <= rtol * max(1.0, abs(best[1]))

    def late() -> bool:
        return deadline is not None and time.monotonic() > deadline

    iterations = 0
    for _ in range(100):
        if done() or late():
            break
        w = capped_scale(w * g**rho, n)
        try:
            f, g = crit(w)
        except np.linalg.LinAlgError:  # weights underflowed to a singular design
            break
        iterations += 1
        bound = certified_bound(f, g, w, n, criterion)
        best = (w, f, min(bound, best[2]))
    status = "optimal"
    w = best[0]
    idx = np.flatnonzero(w >= 1e-2 * w.max())
    if idx.size > 300:
        idx = np.sort(np.argsort(-w)[:300])
    while not done():
        if late():
            status = "time_limit"
            break
        if idx.size > max_support:
            status = "support_limit"
            break
        f_now = best[1]
        try:
            ws, threshold, steps = _barrier_newton(
                crit, idx, w[idx], n, best[2] - f_now, rtol * max(1.0, abs(f_now))
            )
        except (np.linalg.LinAlgError, FloatingPointError):
            status = "newton_failed"
            break
        iterations += steps
        w = np.zeros(K)
        w[idx] = ws
        f, g = crit(w)
        bound = certified_bound(f, g, w, n, criterion)
        best = (w, f, min(bound, best[2]))
        outside = np.flatnonzero((g > threshold) & (w == 0.0))
        if outside.size == 0:
            break  # Newton's tolerance and the certificate disagree only by round-off
        join = outside[np.argsort(-g[outside])][: max(100, idx.size // 2)]
        idx = np.union1d(idx[ws > 1e-6], join)
    if status != "optimal" and done():
        status = "optimal"
    return Relaxation(best[0], best[2], FIRST_ORDER, status, best[1], iterations)


def relax(
    factors: FloatArray,
    n: int,
    criterion: str,
    *,
    solver: str | None = None,
    deadline: float | None = None,
) -> Relaxation:
    """The relaxation of choosing ``n`` of the poses whose information factors are
    ``factors`` (K, k, r), its bound in :func:`optim.identification.design.value`'s sense.

    D and A go to :func:`relax_first_order` unless ``solver`` names a conic solver; E goes
    to :func:`relax_conic`.  Each parameter is scaled to unit mean information first
    (``M' = S M S``: log det shifts by ``-2 sum log s``, ``trace M^-1 = trace(S^2 M'^-1)``),
    which changes neither criterion.  A conic solver's D or A weights are certified by
    :func:`certified_bound` too, so an inaccurate end cannot overstate the bound.
    """
    d = unit_scales(np.sum(factors**2, axis=2))
    shift = -2.0 * float(np.sum(np.log(d))) if criterion == "D" else 0.0
    if criterion == "E" or (solver is not None and solver != FIRST_ORDER):
        left = None if deadline is None else deadline - time.monotonic()
        info = factors @ np.swapaxes(factors, 1, 2)
        rel = relax_conic(info, n, criterion, None if solver is None else (solver,), left)
        if criterion == "E":
            return rel
        f, bound = certify(factors * d[None, :, None], rel.weights, n, criterion, d**2)
        return Relaxation(
            rel.weights, bound + shift, rel.solver, rel.status, f + shift, 0, rel.failures
        )
    rel = relax_first_order(
        factors * d[None, :, None], n, criterion, weight=d**2, deadline=deadline
    )
    return Relaxation(
        rel.weights, rel.bound + shift, rel.solver, rel.status, rel.value + shift, rel.iterations
    )


def unit_scales(diagonals: FloatArray) -> FloatArray:
    """``s_j = 1 / sqrt(mean_i M_i[j, j])`` from the poses' information diagonals (K, k):
    the parameters scaled to unit mean information."""
    return 1.0 / np.sqrt(np.maximum(np.mean(diagonals, axis=0), 1e-300))


def certify(
    factors: FloatArray, weights: FloatArray, n: int, criterion: str, weight: FloatArray
) -> tuple[float, float]:
    """The D or A criterion at ``weights`` (projected onto the capped simplex) and its
    certified bound."""
    w = capped_scale(np.clip(weights, 0.0, None) + 1e-15, n)
    crit = _Criterion(factors, criterion, weight)
    try:
        f, g = crit(w)
    except np.linalg.LinAlgError as exc:
        raise SolverError("the relaxed information is singular") from exc
    return f, certified_bound(f, g, w, n, criterion)


def relax_conic(
    info: FloatArray,
    n: int,
    criterion: str,
    solvers: tuple[str, ...] | None = None,
    time_limit_s: float | None = None,
) -> Relaxation:
    """The relaxation in cvxpy, on each installed solver of ``solvers`` in turn until one
    answers ``optimal``.  Raises :class:`SolverError` naming every failure when none does."""
    installed = set(cp.installed_solvers())
    order = [s for s in (solvers or CONIC_SOLVERS) if s in installed]
    if not order:
        raise SolverError(
            f"none of the conic solvers {list(solvers or CONIC_SOLVERS)} is installed"
        )
    failures: list[str] = []
    start = time.monotonic()
    for name in order:
        left = None if time_limit_s is None else time_limit_s - (time.monotonic() - start)
        if left is not None and left <= 0:
            failures.append(f"{name}: no time left")
            break
        try:
            rel = _conic_once(info, n, criterion, name, left)
        except SolverError as exc:
            failures.append(f"{name}: {exc}")
            continue
        return Relaxation(
            rel.weights, rel.bound, rel.solver, rel.status, rel.value, 0, tuple(failures)
        )
    raise SolverError(f"the {criterion}-optimal relaxation failed: " + "; ".join(failures))


def _conic_once(
    info: FloatArray, n: int, criterion: str, solver: str, time_limit_s: float | None
) -> Relaxation:
    k = info.shape[1]
    # Conic solvers want entries near one: each parameter is scaled to unit mean information
    # (M' = S M S).  log det M = log det M' - 2 sum log s, and trace M^-1 = trace(S^2 M'^-1),
    # so D and A are solved exactly in the scaled form; lambda_min is not invariant under it,
    # so E gets one scalar factor instead.
    if criterion in ("D", "A"):
        d = unit_scales(np.einsum("kii->ki", info))
        c = 1.0
        scaled = info * np.outer(d, d)
    else:
        d = np.ones(k)
        c = float(np.abs(info).max()) or 1.0
        scaled = info / c
    w = cp.Variable(info.shape[0], nonneg=True)
    flat = scaled.reshape(info.shape[0], k * k)
    m = cp.reshape(flat.T @ w, (k, k), order="C")
    m = 0.5 * (m + m.T)
    constraints = [w <= 1, cp.sum(w) == n]
    if criterion == "D":
        objective = cp.Maximize(cp.log_det(m))
    elif criterion == "A":
        # trace(M^-1) = min trace(Y) s.t. [[M, I], [I, Y]] >= 0 (Schur complement): one
        # semidefinite block, some thirty times faster to solve than cvxpy's tr_inv atom.
        y = cp.Variable((k, k), symmetric=True)
        eye = np.eye(k)
        constraints.append(cp.bmat([[m, eye], [eye, y]]) >> 0)
        objective = cp.Minimize(cp.sum(cp.multiply(d**2, cp.diag(y))))
    else:
        objective = cp.Maximize(cp.lambda_min(m))
    prob = cp.Problem(objective, constraints)
    opts = {}
    if time_limit_s is not None:
        opts = {"time_limit": max(time_limit_s, 0.01)} if solver == "CLARABEL" else {}
        if solver == "SCS":
            opts = {"time_limit_secs": max(time_limit_s, 0.01)}
    try:
        with warnings.catch_warnings():  # an inaccurate end is reported below, as a status
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver, **opts)
    except cp.error.SolverError as exc:
        raise SolverError(str(exc)) from exc
    except BaseException as exc:
        # Clarabel is Rust: a panic inside it (an eigen-decomposition of a degenerate cone,
        # e.g. an information matrix of NaNs) reaches Python as pyo3's PanicException, a
        # BaseException that would end the process.  It is a solver failure like any other.
        if type(exc).__name__ != "PanicException":
            raise
        raise SolverError(str(exc)) from exc
    if w.value is None or prob.status != "optimal":
        # "optimal_inaccurate" (a time limit, or poor conditioning) gives no valid bound.
        raise SolverError(f"ended {prob.status}")
    weights = np.clip(np.asarray(w.value, dtype=float), 0.0, 1.0)
    if criterion == "D":
        bound = float(prob.value) - 2.0 * float(np.sum(np.log(d)))
    elif criterion == "A":
        bound = -float(prob.value) / c
    else:
        bound = float(prob.value) * c
    return Relaxation(weights, bound, solver, str(prob.status), bound)
