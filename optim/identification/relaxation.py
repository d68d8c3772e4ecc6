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

E-optimality (``lambda_min``, not smooth): :func:`relax_e`, a barrier on the epigraph
over a working set of poses with column generation, certified over the whole pool by the
dual matrix (:func:`e_bound`).  Designs with extra constraints, and E when that fails, stay
with a conic solver through cvxpy; a solver that fails is followed by the next installed
one.
"""

from __future__ import annotations

import dataclasses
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


def block_sums(m: FloatArray, r: int) -> FloatArray:
    """The sums of ``m``'s ``r x r`` blocks: ``out[i, j] = sum_ab m[i r + a, j r + b]``
    for a square ``m`` of side ``s r``.  Slice by slice: numpy's sum over axes (1, 3) of
    the ``(s, r, s, r)`` view took eight times as long (2.2 ms at s = 168, r = 3), a third
    of each Newton step of the E barrier."""
    s = m.shape[0] // r
    rows = m.reshape(s, r, s * r)
    acc = rows[:, 0].copy()
    for a in range(1, r):
        acc += rows[:, a]
    cols = acc.reshape(s, s, r)
    out = cols[..., 0].copy()
    for b in range(1, r):
        out += cols[..., b]
    return out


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
            g = b.T @ b  # H_ij = -|L_i^T M^-1 L_j|_F^2
            return f, grad, -block_sums(g * g, r)
        e = self.root_weight[:, None] * (cinv.T @ b)  # W^1/2 M^-1 L
        f = -float(np.sum((cinv * self.root_weight[None, :]) ** 2))
        grad = (e * e).sum(0).reshape(s, r).sum(1)
        if not hessian:
            return f, grad
        p = b.T @ b
        q = e.T @ e  # H_ij = -2 tr(W M^-1 M_i M^-1 M_j M^-1)
        return f, grad, -2.0 * block_sums(p * q, r)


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
    to :func:`relax_e` (to :func:`relax_conic` on the whole pool if that fails, or when
    ``solver`` names a conic solver).  Each parameter is scaled to unit mean information first
    (``M' = S M S``: log det shifts by ``-2 sum log s``, ``trace M^-1 = trace(S^2 M'^-1)``),
    which changes neither criterion.  A conic solver's D or A weights are certified by
    :func:`certified_bound` too, so an inaccurate end cannot overstate the bound.
    """
    if criterion == "E" and solver in (None, E_COLUMNS):
        try:
            return relax_e(factors, n, deadline=deadline)
        except SolverError as exc:  # the whole pool's program, as before
            left = None if deadline is None else deadline - time.monotonic()
            info = factors @ np.swapaxes(factors, 1, 2)
            rel = relax_conic(info, n, "E", None, left)
            return dataclasses.replace(rel, failures=(f"{E_COLUMNS}: {exc}", *rel.failures))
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


#: The E relaxation's method name (:func:`relax_e`).
E_COLUMNS = "barrier+columns"


def e_bound(info: FloatArray, z: FloatArray, n: int) -> tuple[float, FloatArray]:
    """The E relaxation's bound from any ``Z >= 0`` (its trace scaled to one):
    ``lambda_min(M(w)) <= <Z, M(w)> = sum w_i <Z, M_i>`` for every ``w`` on the capped
    simplex, whose largest right side puts weight one on the ``n`` largest
    ``c_i = <Z, M_i>``.  Returns the bound and ``c``; the bound holds whatever ``Z``."""
    vals, vecs = np.linalg.eigh(0.5 * (z + z.T))
    vals = np.clip(vals, 0.0, None)
    if not vals.sum() > 0:
        raise SolverError("the E bound needs a nonzero dual matrix")
    z = (vecs * (vals / vals.sum())) @ vecs.T
    c = np.einsum("kij,ij->k", info, z)
    return float(np.sum(np.partition(c, c.size - n)[-n:])), c


def relax_e(
    factors: FloatArray,
    n: int,
    *,
    rtol: float = 1e-7,
    deadline: float | None = None,
) -> Relaxation:
    """The E-optimal relaxation ``max lambda_min(M(w))`` on the capped simplex
    (``M_i = L_i L_i^T``, ``factors`` (K, k, r)), by column generation over a working set
    of poses:

    1. the working set's relaxation by a logarithmic barrier on the epigraph
       (``M(w) - t I >= 0``, :func:`_e_restricted_barrier`; the conic solver through cvxpy
       if Newton's method fails there), whose central path gives the dual matrix
       ``Z = S^-1 / tr S^-1``;
    2. ``Z`` bounds the whole pool (:func:`e_bound`), and the poses whose ``<Z, M_i>``
       reaches the working set's top ``n`` join it, until the bound meets ``lambda_min``
       at the weights to ``rtol``.

    The whole pool's semidefinite program is what made the E relaxation slow (its LMI has a
    dense column per pose); a working set of a hundred or two is solved in milliseconds a
    Newton step.  The bound is certified whatever the iterate; ``status`` is ``time_limit``
    or ``not_converged`` when it stopped with a gap."""
    size, k, _ = factors.shape
    if size <= n:
        raise SolverError(f"the pool has {size} poses, not more than the {n} to choose")
    info = factors @ np.swapaxes(factors, 1, 2)
    c = float(np.abs(info).max()) or 1.0
    scaled, roots = info / c, factors / np.sqrt(c)
    try:
        z0 = np.linalg.inv(scaled.sum(0))  # the whole pool's weakest directions first
    except np.linalg.LinAlgError as exc:
        raise SolverError("the pool's total information is singular") from exc
    best_u, score = e_bound(scaled, z0, n)
    work = np.sort(np.argsort(-score)[: min(size, max(4 * n, 100))])
    best_w = np.full(size, n / size)  # a feasible start, and a bound, before any round
    best_f = float(np.linalg.eigvalsh(scaled.sum(0) * (n / size))[0])
    status, steps = "optimal", 0
    while True:
        if deadline is not None and time.monotonic() > deadline:
            status = "time_limit"
            break
        try:
            w_work, z, taken = _e_restricted_barrier(roots[work], n, 0.1 * rtol, deadline)
            steps += taken
        except (SolverError, np.linalg.LinAlgError):
            left = None if deadline is None else deadline - time.monotonic()
            w_work, z = _e_restricted(scaled[work], n, left)
        w = np.zeros(size)
        w[work] = w_work
        f = float(np.linalg.eigvalsh(np.einsum("k,kij->ij", w, scaled))[0])
        u, cz = e_bound(scaled, z, n)
        if f > best_f:
            best_w, best_f = w, f
        best_u = min(best_u, u)
        if best_u - best_f <= rtol * abs(best_f):
            break
        inside = np.zeros(size, dtype=bool)
        inside[work] = True
        level = float(np.partition(cz[work], work.size - n)[work.size - n])
        join = np.flatnonzero(~inside & (cz >= level * (1 - 1e-9)))
        if join.size == 0:  # the set holds every pose that could lift the bound
            status = "not_converged"
            break
        join = join[np.argsort(-cz[join])][: max(50, work.size // 2)]
        work = np.union1d(work[w_work > 1e-9], join)
        if work.size <= n:
            work = np.union1d(work, np.argsort(-cz)[: 2 * n])
    return Relaxation(best_w, best_u * c, E_COLUMNS, status, best_f * c, steps)


class _EBarrier:
    """``phi(w, t) = t + mu (log det S + sum log w + log(1 - w))``, ``S = M(w) - t I``, on
    the poses ``idx`` (columns as in :class:`_Criterion`), its gradient and Hessian:

    * ``d phi / d w_i = mu tr(S^-1 M_i) + mu (1/w_i - 1/(1 - w_i))``,
      ``d phi / d t = 1 - mu tr S^-1``;
    * ``d2 / d w_i d w_j = -mu |L_i^T S^-1 L_j|_F^2`` (minus the box barrier's diagonal),
      ``d2 / d w_i d t = mu |S^-1 L_i|_F^2``, ``d2 / d t2 = -mu |S^-1|_F^2``."""

    def __init__(self, columns: FloatArray, k: int, r: int) -> None:
        self.cols, self.k, self.r = columns, k, r

    def merit(self, w: FloatArray, t: float, mu: float) -> float:
        if np.any(w <= 0) or np.any(w >= 1):
            return -np.inf
        m = (self.cols * np.repeat(w, self.r)) @ self.cols.T - t * np.eye(self.k)
        try:
            chol = np.linalg.cholesky(m)
        except np.linalg.LinAlgError:
            return -np.inf
        logdet = 2.0 * float(np.log(np.diag(chol)).sum())
        return t + mu * (logdet + float(np.sum(np.log(w) + np.log1p(-w))))

    def newton(self, w: FloatArray, t: float, mu: float) -> tuple[FloatArray, FloatArray]:
        """Gradient and Hessian of ``phi`` in ``(w, t)``."""
        k, r = self.k, self.r
        s = w.size
        m = (self.cols * np.repeat(w, r)) @ self.cols.T - t * np.eye(k)
        chol = np.linalg.cholesky(m)
        cinv = sl.solve_triangular(chol, np.eye(k), lower=True, check_finite=False)
        b = cinv @ self.cols  # C^-1 L: tr(S^-1 M_i) = |B_i|^2
        e = cinv.T @ b  # S^-1 L
        g = np.empty(s + 1)
        g[:s] = mu * ((b * b).sum(0).reshape(s, r).sum(1) + 1.0 / w - 1.0 / (1.0 - w))
        sinv = cinv.T @ cinv
        g[s] = 1.0 - mu * float(np.trace(sinv))
        h = np.empty((s + 1, s + 1))
        gram = b.T @ b
        h[:s, :s] = -mu * block_sums(gram * gram, r)
        h[:s, :s] -= np.diag(mu * (1.0 / w**2 + 1.0 / (1.0 - w) ** 2))
        h[:s, s] = h[s, :s] = mu * (e * e).sum(0).reshape(s, r).sum(1)
        h[s, s] = -mu * float(np.sum(sinv * sinv))
        return g, h

    def dual(self, w: FloatArray, t: float) -> FloatArray:
        """``S^-1``, whose trace-one scaling is the dual matrix of the central path."""
        m = (self.cols * np.repeat(w, self.r)) @ self.cols.T - t * np.eye(self.k)
        return np.linalg.inv(m)


def _e_center(bar: _EBarrier, w: FloatArray, t: float, mu: float) -> tuple[FloatArray, float, int]:
    """Newton's method on ``phi`` to the central point of ``mu``, keeping ``sum w`` (each
    step is projected on ``sum dw = 0``); returns ``w``, ``t`` and the steps."""
    s = w.size
    e = np.zeros(s + 1)
    e[:s] = 1.0
    steps = 0
    for _ in range(50):
        steps += 1
        g, h = bar.newton(w, t, mu)
        try:
            factor = sl.cho_factor(-h, check_finite=False)
            x1 = sl.cho_solve(factor, g, check_finite=False)
            x2 = sl.cho_solve(factor, e, check_finite=False)
        except np.linalg.LinAlgError:  # round-off near the boundary: a symmetric solve
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", sl.LinAlgWarning)
                x = sl.solve(-h, np.c_[g, e], assume_a="sym", check_finite=False)
            x1, x2 = x[:, 0], x[:, 1]
        nu = -float(e @ x1) / float(e @ x2)  # the multiplier of sum dw = 0
        d = x1 + nu * x2
        decrement = float(d @ g)
        if decrement < 0.1 * mu:
            break
        dw, dt = d[:s], float(d[s])
        step = 1.0
        if (dw < 0).any():
            step = min(step, 0.99 * float(np.min(-w[dw < 0] / dw[dw < 0])))
        if (dw > 0).any():
            step = min(step, 0.99 * float(np.min((1.0 - w[dw > 0]) / dw[dw > 0])))
        here = bar.merit(w, t, mu)
        while bar.merit(w + step * dw, t + step * dt, mu) < here + 0.25 * step * decrement:
            step *= 0.5
            if step < 1e-14:
                return w, t, steps
        w, t = w + step * dw, t + step * dt
    return w, t, steps


def _e_restricted_barrier(
    factors: FloatArray, n: int, rtol: float, deadline: float | None = None
) -> tuple[FloatArray, FloatArray, int]:
    """``max t`` s.t. ``sum w_i M_i - t I >= 0`` on the capped simplex over the poses
    ``factors`` (``M_i = L_i L_i^T``) by the barrier path of :class:`_EBarrier`, ``mu`` cut
    tenfold after each centring until the barrier's gap ``mu (k + 2 s)`` is below
    ``rtol * t``: the weights, the dual matrix ``S^-1`` of the last centre, the steps."""
    s, k, r = factors.shape
    cols = np.ascontiguousarray(np.transpose(factors, (1, 0, 2)).reshape(k, s * r))
    bar = _EBarrier(cols, k, r)
    w = _interior(np.full(s, n / s), n, 1e-6)
    lam = float(np.linalg.eigvalsh((cols * np.repeat(w, r)) @ cols.T)[0])
    if not lam > 0:
        raise SolverError("the working set does not fix every parameter")
    t, mu, steps = 0.5 * lam, lam / (k + 2 * s), 0
    while True:
        w, t, taken = _e_center(bar, w, t, mu)
        steps += taken
        late = deadline is not None and time.monotonic() > deadline
        if mu * (k + 2 * s) < rtol * abs(t) or late:  # a late centre still bounds
            return w, bar.dual(w, t), steps
        mu *= 0.1


def _e_restricted(
    info: FloatArray, n: int, time_limit_s: float | None
) -> tuple[FloatArray, FloatArray]:
    """``max t`` s.t. ``sum w_i M_i - t I >= 0``, ``0 <= w <= 1``, ``sum w = n`` over the
    poses ``info``, in Clarabel (the fallback when the barrier's Newton method fails): the
    weights and the LMI's dual matrix."""
    m_poses, k, _ = info.shape
    w = cp.Variable(m_poses, nonneg=True)
    t = cp.Variable()
    m = cp.reshape(info.reshape(m_poses, k * k).T @ w, (k, k), order="C")
    lmi = 0.5 * (m + m.T) - t * np.eye(k) >> 0
    prob = cp.Problem(cp.Maximize(t), [w <= 1, cp.sum(w) == n, lmi])
    # the bound is as good as the dual matrix: to round-off
    opts = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
    if time_limit_s is not None:
        opts["time_limit"] = max(time_limit_s, 0.01)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver="CLARABEL", **opts)
    except cp.error.SolverError as exc:
        raise SolverError(str(exc)) from exc
    except BaseException as exc:  # Clarabel's Rust panic (see _conic_once)
        if type(exc).__name__ != "PanicException":
            raise
        raise SolverError(str(exc)) from exc
    # an inaccurate end still gives weights and a dual matrix: the bound is certified from
    # them (e_bound), so accuracy only decides how tight it is
    ended = prob.status in ("optimal", "optimal_inaccurate")
    if w.value is None or lmi.dual_value is None or not ended:
        raise SolverError(f"the restricted E relaxation ended {prob.status}")
    return np.clip(np.asarray(w.value, dtype=float), 0.0, 1.0), np.asarray(lmi.dual_value)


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
