"""Which poses of a measured pool to identify from: chosen by index, never moved.

The pool's Jacobian rows ``J_i`` (3 x u, whitened, over the identifiable set) give the
information of a subset ``S``, ``M_S = sum_{i in S} J_i^T J_i``.  Criteria:

* ``D``: maximise ``log det M_S`` (the parameters' confidence volume);
* ``prediction`` (I-optimality over the envelope): minimise the mean prediction variance
  ``(1/K) sum_k trace(J_k M_S^-1 J_k^T)`` over the envelope's poses ``k`` (the whole pool,
  or validation poses): what a calibration is judged by, the error at poses it was not
  identified from, so poses spread where the robot will work;
* ``coverage``: the farthest-point choice in joint space (each new pose the one farthest from
  those chosen): no model at all, a guard against unmodelled error that a model's
  criteria cannot see.

Greedy forward selection, then Fedorov exchange sweeps (swap a chosen pose for one outside
when that improves the criterion) until no swap helps or the time budget ends.
"""

from __future__ import annotations

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput

CRITERIA = ("D", "prediction", "coverage")


def _value(criterion: str, m: np.ndarray, envelope: np.ndarray) -> float:
    """The criterion to maximise; ``envelope`` is ``E = (1/K) sum_k J_k^T J_k``, so the
    mean prediction variance is ``trace(M^-1 E)``."""
    sign, logdet = np.linalg.slogdet(m)
    if sign <= 0:
        return -np.inf
    if criterion == "D":
        return float(logdet)
    return -float(np.trace(np.linalg.solve(m, envelope)))


def _coverage(q: np.ndarray, count: int) -> list[int]:
    wrapped = np.stack([np.cos(q), np.sin(q)], axis=-1).reshape(q.shape[0], -1)
    centre = wrapped.mean(axis=0)
    chosen = [int(np.argmax(np.linalg.norm(wrapped - centre, axis=1)))]
    dist = np.linalg.norm(wrapped - wrapped[chosen[0]], axis=1)
    while len(chosen) < count:
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(wrapped - wrapped[i], axis=1))
    return chosen


def choose(
    rows: np.ndarray,
    count: int,
    criterion: str = "prediction",
    envelope: np.ndarray | None = None,
    q: np.ndarray | None = None,
    ridge: float = 1e-9,
) -> tuple[list[int], float, int]:
    """Indices of ``count`` poses of the pool's Jacobian rows (P, 3, u), the criterion's
    value and the exchange sweeps made.  ``envelope``: (K, 3, u) rows the prediction
    variance is averaged over (default the pool); ``q``: joint values for ``coverage``."""
    n_pool, _, u = rows.shape
    if criterion not in CRITERIA:
        raise InvalidInput("selection.criterion", f"must be one of {list(CRITERIA)}")
    if not u <= 3 * count <= 3 * n_pool:
        raise InvalidInput(
            "selection.count",
            f"must be between {int(np.ceil(u / 3))} (the {u} identifiable parameters need "
            f"{u} coordinates) and the pool's {n_pool} poses",
        )
    if criterion == "coverage":
        if q is None:
            raise InvalidInput("selection.criterion", "coverage needs the joint values")
        return _coverage(q, count), 0.0, 0
    info = np.einsum("pia,pib->pab", rows, rows)
    env_rows = rows if envelope is None else envelope
    env = np.einsum("kia,kib->ab", env_rows, env_rows) / env_rows.shape[0]
    scale = np.trace(info.sum(axis=0)) / u
    base = np.eye(u) * ridge * scale
    chosen: list[int] = []
    m = base.copy()
    for _ in range(count):
        budget.check("pose selection", "selection.count")
        best, best_v = -1, -np.inf
        for i in range(n_pool):
            if i in chosen:
                continue
            v = _value(criterion, m + info[i], env)
            if v > best_v:
                best, best_v = i, v
        chosen.append(best)
        m = m + info[best]
    value = _value(criterion, m, env)
    sweeps = 0
    improved = True
    while improved and sweeps < 20 and not budget.expired():
        improved = False
        sweeps += 1
        for pos in range(count):
            if budget.expired():
                break
            out = chosen[pos]
            m_out = m - info[out]
            best, best_v = out, value
            for i in range(n_pool):
                if i in chosen:
                    continue
                v = _value(criterion, m_out + info[i], env)
                if v > best_v + 1e-12 * abs(best_v):
                    best, best_v = i, v
            if best != out:
                chosen[pos], m, value, improved = best, m_out + info[best], best_v, True
    return sorted(chosen), float(value), sweeps
