"""Which scale bars (or reference lengths), from candidate placements between the network's
nests: a convex relaxation with a certified bound, rounded and exchanged, as the pose
design chooses poses.

The criterion is the A-criterion of the targets, ``A(S) = sum_t tr Q_tt`` (mm^2), with
``Q`` the targets' covariance when the bars ``S`` are measured too.  With the normal matrix
``N(w) = N_0 + sum_j w_j a_j^T a_j / sigma_j^2`` (``a_j`` the bar's row over the unknowns,
``w_j`` its weight, 1 when chosen) the targets' covariance under the network's datum is

* fixed datum: ``Q = N^-1``, so ``A = tr(E^T N(w)^-1 E)`` (``E`` picks the targets'
  coordinates);
* free datum (inner constraints over the datum points): ``Q = S N^+ S^T`` with the
  S-transformation ``S`` to those points, and, ``H`` an orthonormal basis of the null
  motions (which no bar changes: a bar sees neither a translation nor a rotation, and the
  scale must already be fixed), ``N^+ = (N + H H^T)^-1 - H H^T``; so
  ``A = tr(X^T (N(w) + H H^T)^-1 X) - tr(X^T H H^T X)`` with ``X = S^T E``.

Both are ``matrix_frac`` of an affine matrix in ``w``: convex.  Relaxed to ``0 <= w <= 1``,
``sum w = k``, the optimum is a lower bound on every choice of ``k`` bars, to the conic
solver's tolerance (cvxpy, an SDP: SCS, then Clarabel); its largest ``k`` weights are
rounded up, then exchanged one for one
while that lowers ``A`` (Fedorov).  The answer gives the chosen bars, ``A`` of the choice,
the bound and the gap between them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from caldoe.optim import budget
from caldoe.optim.arrays import FloatArray
from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.adjustment import Solution, solve
from caldoe.optim.networks.datum import helmert_directions, null_motions
from caldoe.optim.networks.model import Network, ScaleBar

#: The most unknowns whose dense normal matrix the relaxation forms.
MAX_UNKNOWNS = 1500


@dataclass(frozen=True)
class BarChoice:
    chosen: tuple[int, ...]  # candidate indices
    value: float  # A of the choice, mm^2
    bound: float | None  # the relaxation's lower bound, mm^2
    relaxation: str  # solver and status
    weights: FloatArray  # the relaxation's w
    exchanges: int


def _dense(sol: Solution) -> tuple[FloatArray, FloatArray]:
    """The design matrix (n, u) over the unknowns (blocks, then small) and the weights."""
    lay, rows = sol.layout, sol.rows
    n, u = rows.a_small.shape[0], lay.n_unknowns
    a = np.zeros((n, u))
    a[:, 3 * lay.n_blocks :] = rows.a_small
    has = np.flatnonzero(rows.block >= 0)
    for c in range(3):
        a[has, 3 * rows.block[has] + c] = rows.a_block[has, c]
    return a, 1.0 / sol.std**2


def _target_columns(sol: Solution) -> list[int]:
    lay, cols = sol.layout, []
    for t in range(len(sol.net.targets)):
        if lay.block[t] >= 0:
            cols += [3 * lay.block[t] + c for c in range(3)]
        elif lay.target_cols[t] >= 0:
            cols += [3 * lay.n_blocks + lay.target_cols[t] + c for c in range(3)]
    return cols


def _bar_row(sol: Solution, bar: ScaleBar) -> FloatArray:
    lay, ti = sol.layout, sol.net.target_index()
    row = np.zeros(lay.n_unknowns)
    ia, ib = ti[bar.target_a], ti[bar.target_b]
    diff = sol.points[ia] - sol.points[ib]
    unit = diff / np.linalg.norm(diff)
    for t, sign in ((ia, 1.0), (ib, -1.0)):
        if lay.block[t] >= 0:
            row[3 * lay.block[t] : 3 * lay.block[t] + 3] = sign * unit
        elif lay.target_cols[t] >= 0:
            c = 3 * lay.n_blocks + lay.target_cols[t]
            row[c : c + 3] = sign * unit
    return row


@dataclass(frozen=True)
class Criterion:
    """``A(w) = tr(X^T (N_0 + H H^T + sum w_j b_j b_j^T)^-1 X) - offset``."""

    base: FloatArray  # N_0 + H H^T
    x: FloatArray
    offset: float
    rows: FloatArray  # b_j = a_j / sigma_j (C, u)

    def value(self, chosen: list[int] | tuple[int, ...]) -> float:
        m = self.base + self.rows[list(chosen)].T @ self.rows[list(chosen)]
        return float(np.trace(self.x.T @ np.linalg.solve(m, self.x))) - self.offset


def criterion(net: Network, candidates: list[ScaleBar]) -> Criterion:
    """The A-criterion of the targets as a function of which candidates are measured."""
    sol = solve(net)
    if sol.layout.n_unknowns > MAX_UNKNOWNS:
        raise InvalidInput(
            "scale_bar_candidates",
            f"the relaxation forms the dense normal matrix: at most {MAX_UNKNOWNS} unknowns "
            f"(this network has {sol.layout.n_unknowns})",
        )
    a, w = _dense(sol)
    n0 = a.T @ (w[:, None] * a)
    e = np.zeros((sol.layout.n_unknowns, 0))
    cols = _target_columns(sol)
    e = np.zeros((sol.layout.n_unknowns, len(cols)))
    e[cols, np.arange(len(cols))] = 1.0
    x, offset, base = e, 0.0, n0
    if sol.constraints:
        lay, rows = sol.layout, sol.rows
        ti = net.target_index()
        chosen = net.datum.points or tuple(t.name for t in net.targets)
        centre = sol.points[[ti[n] for n in chosen]].mean(axis=0)
        g = helmert_directions(net, lay, sol.poses, sol.points, centre)
        free = null_motions(rows, lay, sol.std, g)
        h, _ = np.linalg.qr(g[free].T)  # orthonormal null motions (u, d)
        keep = np.zeros(lay.n_unknowns)
        for name in chosen:
            t = ti[name]
            if lay.block[t] >= 0:
                keep[3 * lay.block[t] : 3 * lay.block[t] + 3] = 1.0
            elif lay.target_cols[t] >= 0:
                c = 3 * lay.n_blocks + lay.target_cols[t]
                keep[c : c + 3] = 1.0
        # S = I - H (H^T K H)^-1 H^T K, K the datum points' coordinates
        hk = h.T * keep
        s = np.eye(lay.n_unknowns) - h @ np.linalg.solve(hk @ h, hk)
        x = s.T @ e
        base = n0 + h @ h.T
        offset = float(np.trace(x.T @ h @ h.T @ x))
    rows_c = np.array([_bar_row(sol, b) / b.std_mm for b in candidates])
    for j, bar in enumerate(candidates):
        if sol.constraints and np.linalg.norm(rows_c[j] @ h) > 1e-6 * np.linalg.norm(rows_c[j]):
            raise InvalidInput(
                f"scale_bar_candidates.{j}",
                "this bar would fix a motion the network leaves free (its scale): give the "
                "network its scale first (a distance, or one bar among scale_bars)",
            )
        del bar
    return Criterion(base, x, offset, rows_c)


def choose(net: Network, candidates: list[ScaleBar], k: int) -> BarChoice:
    """``k`` of ``candidates`` for the A-criterion: relaxation, rounding, exchange."""
    if not 1 <= k <= len(candidates):
        raise InvalidInput("scale_bars_to_choose", f"must be between 1 and {len(candidates)}")
    crit = criterion(net, candidates)
    weights, bound, how = _relaxed(crit, k)
    order = np.argsort(-weights, kind="stable")
    chosen = sorted(int(j) for j in order[:k])
    value = crit.value(chosen)
    exchanges = 0
    improved = True
    while improved and not budget.expired():
        improved = False
        for i in list(chosen):
            for j in range(len(candidates)):
                if j in chosen:
                    continue
                trial = sorted(set(chosen) - {i} | {j})
                v = crit.value(trial)
                if v < value * (1 - 1e-12):
                    chosen, value, improved = trial, v, True
                    exchanges += 1
                    break
            if improved:
                break
    if bound is not None:
        bound = min(bound, value)  # the solver's own tolerance
    return BarChoice(tuple(chosen), value, bound, how, weights, exchanges)


def _relaxed(crit: Criterion, k: int) -> tuple[FloatArray, float | None, str]:
    """The relaxation's weights and bound (``None`` when every solver failed: the weights
    are then uniform and the answer has no certified bound)."""
    import cvxpy as cp

    c, u = crit.rows.shape
    # Jacobi scaling (tr(X^T M^-1 X) = tr((DX)^T (DMD)^-1 DX)) and the objective in units of
    # its value at uniform weights: the raw one spans ten decades (angles weigh 1e10 rad^-2)
    d = 1.0 / np.sqrt(np.maximum(np.diag(crit.base), 1e-300))
    scaled = Criterion(crit.base * np.outer(d, d), crit.x * d[:, None], crit.offset, crit.rows * d)
    unit = max(abs(scaled.value(list(range(c)))), 1e-300)
    crit = Criterion(scaled.base, scaled.x / np.sqrt(unit), crit.offset / unit, scaled.rows)
    w = cp.Variable(c)
    # sum_j w_j b_j b_j^T as one affine map of w (one column per candidate): a sum of
    # c scaled matrices costs cvxpy's canonicalization c times more
    outer = np.einsum("ji,jk->ikj", crit.rows, crit.rows).reshape(u * u, c)
    m = crit.base + cp.reshape(outer @ w, (u, u), order="C")
    m = (m + m.T) / 2  # symmetric by construction; cvxpy wants to see it
    problem = cp.Problem(
        cp.Minimize(cp.matrix_frac(crit.x, m) - crit.offset), [w >= 0, w <= 1, cp.sum(w) == k]
    )
    failures = []
    # SCS first: the relaxation is one dense PSD cone, where Clarabel's interior point
    # factors its KKT system densely (20 s against SCS's 1.5 s at 48 unknowns, 14 bars)
    for solver, opts in (("SCS", {"eps_abs": 1e-6, "eps_rel": 1e-6}), ("CLARABEL", {})):
        if budget.expired():
            break
        try:
            with warnings.catch_warnings():  # an inaccurate solve is judged below
                warnings.simplefilter("ignore")
                problem.solve(solver=solver, **opts)
        except cp.error.SolverError as exc:
            failures.append(f"{solver}: {exc}")
            continue
        if problem.status in ("optimal", "optimal_inaccurate") and w.value is not None:
            return (
                np.clip(np.asarray(w.value), 0, 1),
                float(problem.value) * unit,
                f"{solver.lower()} {problem.status}",
            )
        failures.append(f"{solver}: {problem.status}")
    return np.full(c, k / c), None, "failed: " + "; ".join(failures)
