"""Exact pose designs from a pool: greedy construction and best-swap (Fedorov) exchange.

Each pose's information is low rank, ``M_i = L_i L_i^T`` with ``L_i`` of ``k x r`` (``r = 3``:
one tool point).  With ``C C^T = M`` the design's Cholesky factor and ``B_i = C^-1 L_i``,
every update is a small determinant or solve (the matrix determinant lemma and Woodbury),
vectorised over the whole pool:

* adding pose ``j``: ``det(M + M_j) / det M = det(I_r + B_j^T B_j)``;
* swapping chosen ``i`` for ``j``: ``det(M + M_j - M_i) / det M = det(I_2r + U^T [B_j, -B_i])``
  with ``U = [B_j, B_i]``, and ``trace(W M'^-1) = trace(W M^-1) -
  trace((S + U^T U)^-1 V^T V)``, ``S = diag(I_r, -I_r)``, ``V = W^1/2 C^-T U``.

The best-swap exchange (Fedorov 1972) takes, at each step, the single swap that improves
the criterion most, and stops when none does: the answer is a local optimum no single
exchange improves.  The E-criterion (not a smooth function of low-rank updates) keeps the
modified Fedorov exchange of Cook and Nachtsheim (1980) with eigenvalues.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sl

from caldoe.optim.propagation.observations import FloatArray

#: Pool columns per block of the swap evaluation (bounds its memory: N x block x 36 doubles).
SWAP_BLOCK = 2048


def _criterion(m: FloatArray, criterion: str, root_weight: FloatArray) -> float:
    """log det M or -trace(W M^-1) (-inf when M is singular)."""
    try:
        chol = np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        return -np.inf
    if criterion == "D":
        return 2.0 * float(np.log(np.diag(chol)).sum())
    cinv = sl.solve_triangular(chol, np.eye(m.shape[0]), lower=True, check_finite=False)
    return -float(np.sum((cinv * root_weight[None, :]) ** 2))


class _Design:
    """The factors ``B = C^-1 L`` (and, for A, ``E = W^1/2 M^-1 L``) of a design's
    information ``m``, for every pose of the pool, (K, k, r)."""

    def __init__(
        self, factors: FloatArray, m: FloatArray, criterion: str, root_weight: FloatArray
    ) -> None:
        K, k, r = factors.shape
        chol = np.linalg.cholesky(m)
        cinv = sl.solve_triangular(chol, np.eye(k), lower=True, check_finite=False)
        columns = np.transpose(factors, (1, 0, 2)).reshape(k, K * r)
        self.b = np.transpose((cinv @ columns).reshape(k, K, r), (1, 0, 2))
        self.gram = np.einsum("kar,kas->krs", self.b, self.b)  # B_j^T B_j
        if criterion == "A":
            e = (root_weight[:, None] * (cinv.T @ cinv)) @ columns
            self.e = np.transpose(e.reshape(k, K, r), (1, 0, 2))
            self.egram = np.einsum("kar,kas->krs", self.e, self.e)


def _cross(left: FloatArray, right: FloatArray) -> FloatArray:
    """``left_i^T right_j`` for every pair, (N, K, r, r), as one matrix product."""
    n, k, r = left.shape
    K = right.shape[0]
    flat = np.transpose(left, (1, 0, 2)).reshape(k, n * r).T @ np.transpose(
        right, (1, 0, 2)
    ).reshape(k, K * r)
    return np.transpose(flat.reshape(n, r, K, r), (0, 2, 1, 3))


def _det3(a: FloatArray) -> FloatArray:
    """Determinants of a stack of 3 x 3 matrices, elementwise (no per-matrix LAPACK call)."""
    return (
        a[..., 0, 0] * (a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1])
        - a[..., 0, 1] * (a[..., 1, 0] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 0])
        + a[..., 0, 2] * (a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0])
    )


def greedy(
    factors: FloatArray,
    n: int,
    criterion: str,
    weight: FloatArray,
    deadline: float | None = None,
) -> tuple[FloatArray, bool]:
    """``n`` poses added one at a time, each the one that improves the D or A criterion
    most (of a lightly regularised information while it is singular).  Returns the indices
    and whether it finished before ``deadline``."""
    K, k, r = factors.shape
    root = np.sqrt(weight)
    scale = float(np.mean(np.einsum("kar,kar->k", factors, factors))) / k
    m = 1e-8 * scale * np.eye(k)
    chosen: list[int] = []
    eye = np.eye(r)
    for _ in range(n):
        if deadline is not None and time.monotonic() > deadline:
            return np.array(chosen), False
        des = _Design(factors, m, criterion, root)
        if criterion == "D":
            gain = np.linalg.slogdet(eye + des.gram)[1]
        else:  # the decrease of trace(W M^-1)
            gain = np.einsum("kii->k", np.linalg.solve(eye + des.gram, des.egram))
        gain[chosen] = -np.inf
        j = int(np.argmax(gain))
        chosen.append(j)
        m = m + factors[j] @ factors[j].T
    return np.array(chosen), True


def best_swap(
    factors: FloatArray,
    start: FloatArray,
    criterion: str,
    weight: FloatArray,
    *,
    max_swaps: int = 10_000,
    deadline: float | None = None,
) -> tuple[FloatArray, float, bool]:
    """Best-swap exchange from ``start`` (module docstring) for D or A.

    Returns the design, its criterion (log det M or -trace(W M^-1), in the factors'
    scaling) and whether it converged (no swap improves) before ``deadline``.
    """
    K, k, r = factors.shape
    root = np.sqrt(weight)
    chosen = np.array(start, dtype=int)
    m = np.einsum("iar,ibr->ab", factors[chosen], factors[chosen])
    current = _criterion(m, criterion, root)
    if not np.isfinite(current):
        return chosen, current, True  # a singular start: the caller picks another
    sign = np.diag(np.r_[np.ones(r), -np.ones(r)])
    for _ in range(max_swaps):
        if deadline is not None and time.monotonic() > deadline:
            return chosen, current, False
        try:
            des = _Design(factors, m, criterion, root)
        except np.linalg.LinAlgError:  # round-off made the design singular: keep it
            return chosen, current, True
        best, where = current, None
        for lo in range(0, K, SWAP_BLOCK):
            value = _swap_values(des, chosen, slice(lo, min(K, lo + SWAP_BLOCK)), criterion, sign)
            value += current
            value[:, np.isin(np.arange(lo, min(K, lo + SWAP_BLOCK)), chosen)] = -np.inf
            flat = int(np.argmax(value))
            i, j = divmod(flat, value.shape[1])
            if value[i, j] > best:
                best, where = float(value[i, j]), (i, lo + j)
        if where is None or best <= current + 1e-12 * max(1.0, abs(current)):
            return chosen, current, True
        i, j = where
        m = m + factors[j] @ factors[j].T - factors[chosen[i]] @ factors[chosen[i]].T
        chosen[i] = j
        current = _criterion(m, criterion, root)
    return chosen, current, False


def _swap_values(
    des: _Design, chosen: FloatArray, block: slice, criterion: str, sign: FloatArray
) -> FloatArray:
    """The criterion's change for every (chosen i, pool j in ``block``) swap, (N, |block|);
    -inf where the swap makes the information singular.

    D: ``det Z = det(I + G_j) det(I - G_i + X_ij (I + G_j)^-1 X_ij^T)`` (the Schur complement
    of the ``2r x 2r`` matrix of the module docstring, ``X_ij = B_i^T B_j``): for ``r = 3``
    two 3 x 3 determinants in closed form per pair.
    """
    bc, bj = des.b[chosen], des.b[block]
    r = bc.shape[2]
    cross = _cross(bc, bj)  # B_i^T B_j, (N, nb, r, r)
    gi, gj = des.gram[chosen], des.gram[block]
    eye = np.eye(r)
    if criterion == "D" and r == 3:
        add = eye + gj
        root = np.linalg.cholesky(np.linalg.inv(add))  # (I + G_j)^-1 = R R^T
        xr = cross @ root[None]
        schur = (eye - gi)[:, None] + xr @ np.swapaxes(xr, 2, 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = _det3(add)[None] * _det3(schur)
            return np.where(ratio > 1e-13, np.log(np.maximum(ratio, 1e-300)), -np.inf)
    n, nb = cross.shape[:2]
    z = np.empty((n, nb, 2 * r, 2 * r))
    z[:, :, :r, :r] = eye + gj[None]
    z[:, :, :r, r:] = -np.swapaxes(cross, 2, 3)
    z[:, :, r:, :r] = cross
    z[:, :, r:, r:] = eye - gi[:, None]
    s, logdet = np.linalg.slogdet(z)
    singular = (s <= 0) | (logdet < -30.0)
    if criterion == "D":
        return np.where(singular, -np.inf, logdet)
    ecross = _cross(des.e[chosen], des.e[block])
    g = np.empty_like(z)
    g[:, :, :r, :r] = gj[None]
    g[:, :, :r, r:] = np.swapaxes(cross, 2, 3)
    g[:, :, r:, :r] = cross
    g[:, :, r:, r:] = gi[:, None]
    h = np.empty_like(z)
    h[:, :, :r, :r] = des.egram[block][None]
    h[:, :, :r, r:] = np.swapaxes(ecross, 2, 3)
    h[:, :, r:, :r] = ecross
    h[:, :, r:, r:] = des.egram[chosen][:, None]
    safe = np.where(singular[..., None, None], np.eye(2 * r), sign + g)
    with np.errstate(all="ignore"):
        drop = np.einsum("...ii->...", np.linalg.solve(safe, h))
    return np.where(singular, -np.inf, drop)


def fedorov_e(
    info: FloatArray,
    start: FloatArray,
    value,
    max_sweeps: int = 50,
    deadline: float | None = None,
    factors: FloatArray | None = None,
) -> tuple[FloatArray, bool]:
    """Modified Fedorov exchange (Cook and Nachtsheim 1980) for a criterion ``value`` of
    whole information matrices (used for E): each position in turn takes the best candidate.
    Given the candidates' ``factors`` (K, k, r), ``M_j = L_j L_j^T`` (``value`` then is the
    smallest eigenvalue), candidates are screened by an upper bound first
    (:func:`best_by_projection`): the same choice, a fraction of the eigenvalue problems.
    Returns the design and whether it converged before ``deadline``."""
    chosen = list(np.asarray(start, dtype=int))
    m = info[chosen].sum(axis=0)
    current = float(value(m))
    for _ in range(max_sweeps):
        swapped = False
        for pos in range(len(chosen)):
            if deadline is not None and time.monotonic() > deadline:
                return np.array(chosen), False
            rest = m - info[chosen[pos]]
            if factors is not None:
                j, best = best_by_projection(info, factors, rest, chosen, value, current)
            else:
                trial = value(rest + info)
                trial[chosen] = -np.inf
                j = int(np.argmax(trial))
                best = float(trial[j])
            if j >= 0 and best > current + 1e-12 * max(1.0, abs(current)):
                m = rest + info[j]
                chosen[pos] = j
                current = best
                swapped = True
        if not swapped:
            return np.array(chosen), True
    return np.array(chosen), False


#: Candidates whose eigenvalues one screened step computes together.
SCREEN_BLOCK = 8


def projected_bounds(factors: FloatArray, rest: FloatArray, p: int | None = None) -> FloatArray:
    """Upper bounds of ``lambda_min(rest + M_j)`` for every candidate ``j``, ``M_j = L_j
    L_j^T`` (``factors`` (K, k, r)), by Courant-Fischer: for ``V`` with orthonormal
    columns, ``lambda_min(A) = min_x x^T A x / x^T x <= lambda_min(V^T A V)``.

    With ``V`` the eigenvectors of ``rest``'s ``p`` smallest eigenvalues ``Lambda_p``,
    ``V^T (rest + M_j) V = Lambda_p + (V^T L_j)(V^T L_j)^T``: a ``p x p`` problem per
    candidate, exact when ``L_j``'s columns lie in that subspace.  ``p = 1`` is Rayleigh's
    bound ``lambda_1 + v^T M_j v``.  A rank-``r`` update lifts the smallest eigenvalue to
    ``lambda_{r+1}(rest)`` at most (Weyl), so ``p`` is ``r + 1`` unless given: a larger
    one is tighter, but its eigenvalue problems cost more than the exact ones it saves (the
    PUMA pool of ``bench/pose_design.py``, ``r = 3``: the exchange took 5.7, 0.93 and 1.4 s
    with p = 1, 4 and 8)."""
    w, vecs = np.linalg.eigh(rest)
    p = min(factors.shape[2] + 1 if p is None else p, w.size)
    v = vecs[:, :p]
    low = np.swapaxes(v, 0, 1) @ factors  # (K, p, r)
    projected = low @ np.swapaxes(low, 1, 2)
    projected += np.diag(w[:p])
    return np.linalg.eigvalsh(projected)[:, 0]


def best_by_projection(
    info: FloatArray,
    factors: FloatArray,
    rest: FloatArray,
    chosen: list[int],
    value,
    floor: float,
) -> tuple[int, float]:
    """The candidate ``j`` maximising ``lambda_min(rest + M_j)`` (-1 when none beats
    ``floor``), screened by :func:`projected_bounds`.  Candidates are taken by decreasing
    bound, a block at a time, and the search stops once the bound falls below the best
    exact value found (or ``floor``): no candidate left can beat it, so the choice is the
    exhaustive search's."""
    bound = np.maximum(projected_bounds(factors, rest), 0.0)
    bound[chosen] = -np.inf
    order = np.argsort(-bound, kind="stable")
    best, best_j = floor, -1
    for lo in range(0, order.size, SCREEN_BLOCK):
        block = order[lo : lo + SCREEN_BLOCK]
        if bound[block[0]] <= best:
            break
        vals = value(rest + info[block])
        k = int(np.argmax(vals))
        if vals[k] > best:
            best, best_j = float(vals[k]), int(block[k])
    return best_j, best


def greedy_e(
    info: FloatArray,
    n: int,
    value,
    deadline: float | None = None,
    factors: FloatArray | None = None,
) -> tuple[FloatArray, bool]:
    """``n`` poses added one at a time by a criterion ``value`` of whole information matrices
    (used for E).  While the design is still singular (every lambda_min is 0), the pose that
    adds most to log det (of a lightly regularised information) is taken instead.  Given
    the candidates' ``factors``, each step is screened as :func:`fedorov_e`'s are: the same
    choice."""
    k = info.shape[1]
    scale = float(np.mean(np.einsum("kii->k", info))) / k
    singular = 1e-6 * scale
    m = 1e-8 * scale * np.eye(k)
    chosen: list[int] = []
    for _ in range(n):
        if deadline is not None and time.monotonic() > deadline:
            return np.array(chosen), False
        if factors is None:
            trial = value(m + info)
            trial[chosen] = -np.inf
            j, best = int(np.argmax(trial)), float(trial.max())
        else:
            j, best = best_by_projection(info, factors, m, chosen, value, singular)
        if best <= singular:
            trial = np.linalg.slogdet(m + info)[1]
            trial[chosen] = -np.inf
            j = int(np.argmax(trial))
        chosen.append(j)
        m = m + info[j]
    return np.array(chosen), True
