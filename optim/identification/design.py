"""Optimal calibration poses: relaxation with a certified bound, greedy, exchange, refinement.

Each candidate pose ``i`` contributes the information ``M_i = J_i^T Sigma_i^-1 J_i`` of its
tool point, with ``Sigma_i`` the theodolites' covariance *at that point* (distance and
intersection angle matter, baseline errors included) and ``J_i`` the point's sensitivity to
the parameters (columns in mm per unit, angles at a 1 m lever).  ``M_i = L_i L_i^T`` with
``L_i = J_i^T R_i`` (``R_i R_i^T = Sigma_i^-1``) has rank 3, which every step uses.

1. The relaxation (:mod:`optim.identification.relaxation`): weights ``0 <= w_i <= 1,
   sum w = N``; D (``log det M``) and A (``trace M^-1``) by a first-order method with a
   certified bound, E (``lambda_min``) by a conic solver.  Every exact design is feasible
   for it, so its bound bounds what any ``N`` poses from the pool can reach; the answer
   reports the gap.
2. Two starts: the ``N`` largest relaxed weights (rounding) and a greedy construction;
   each improved by exchange until no single swap of a chosen pose for a candidate
   improves it (:mod:`optim.identification.exchange`); the better one is kept.
3. For D and A, Ipopt refines the joint angles as continuous variables from there (joint
   limits and the theodolites' sight limits kept), optionally moving the robot's
   placement and the tool, within the request's time limit.

The per-pose covariance treats poses as independent; the shared baseline error is left to
the prediction (:func:`optim.identification.predicted_covariance`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from threadpoolctl import threadpool_limits

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput, SolverError
from caldoe.optim.identification.exchange import best_swap, fedorov_e, greedy, greedy_e
from caldoe.optim.identification.identify import column_scales
from caldoe.optim.identification.measurement import PointInstrument
from caldoe.optim.identification.model import CalibrationModel
from caldoe.optim.identification.relaxation import Relaxation, relax, unit_scales
from caldoe.optim.propagation.observations import FloatArray

CRITERIA = ("D", "A", "E")


@dataclass(frozen=True)
class Pool:
    """Candidate poses with their per-pose information (only visible ones are kept)."""

    joints: FloatArray  # (K, dof)
    points: FloatArray  # (K, 3) tool points in R_f
    information: FloatArray  # (K, k, k), scaled parameters
    factors: FloatArray  # (K, k, 3): information = factors @ factors^T
    dropped: int  # candidates the theodolites cannot see
    mean_variance: float  # mm^2, the pool's mean per-axis variance


#: How a pose's point is weighted: by its instrument's covariance there (``instrument``;
#: ``triangulation``, the theodolite pair's name for it) or all alike (``equal``).
WEIGHTINGS = ("instrument", "triangulation", "equal")


def pool(
    model: CalibrationModel,
    pair: PointInstrument,
    joints: FloatArray,
    weighting: str = "triangulation",
) -> Pool:
    """The information of every visible candidate pose.

    ``weighting="equal"`` replaces each pose's covariance by the pool's mean variance times
    the identity: the design of a tool that knows no instruments (FIGAROH-style).
    """
    if weighting not in WEIGHTINGS:
        raise InvalidInput("weighting", f"must be one of {list(WEIGHTINGS)}")
    qs = np.atleast_2d(np.asarray(joints, dtype=float))
    k = len(model.identify)
    budget.admit(
        "candidates",
        float(qs.shape[0]) * k * (k + 6),
        f"{qs.shape[0]} candidate poses, each a {k}x{k} information matrix",
    )
    # in blocks, with the deadline checked between them: 20,000 candidates of a 24-link
    # chain took 12 s in one go, past any request's limit before its first check
    blocks = [qs[i : i + POOL_BLOCK] for i in range(0, qs.shape[0], POOL_BLOCK)]
    seen_q, seen_points, jacs, covs, hidden = [], [], [], [], 0
    for block in blocks:
        budget.check("the candidate pool", "candidates")
        points = model.positions(block)
        seen = pair.visibility(points)
        hidden += int((~seen).sum())
        if seen.any():
            seen_q.append(block[seen])
            seen_points.append(points[seen])
            jacs.append(model.jacobians(block[seen]) / column_scales(model.identify))
            covs.append(pair.covariances(points[seen]))
    if not seen_q:
        raise InvalidInput("candidates", "the instrument can see none of the candidate poses")
    mean_var = float(np.mean(np.einsum("nii->n", np.concatenate(covs))) / 3.0)
    factors, info = [], []
    for jac, cov in zip(jacs, covs, strict=True):
        budget.check("the candidate pool", "candidates")
        if weighting == "equal":
            cov = np.broadcast_to(mean_var * np.eye(3), cov.shape)
        try:
            root = np.linalg.cholesky(np.linalg.inv(cov))  # R R^T = Sigma^-1
        except np.linalg.LinAlgError as exc:
            raise InvalidInput(
                getattr(pair, "field", "theodolites.instrument"),
                "the candidates' point covariances are singular",
            ) from exc
        f = np.swapaxes(jac, 1, 2) @ root
        factors.append(f)
        info.append(f @ np.swapaxes(f, 1, 2))
    return Pool(
        np.concatenate(seen_q),
        np.concatenate(seen_points),
        np.concatenate(info),
        np.concatenate(factors),
        hidden,
        mean_var,
    )


#: Candidate poses evaluated at once in :func:`pool` (the deadline is checked between).
POOL_BLOCK = 1024


def value(information: FloatArray, criterion: str) -> FloatArray:
    """Criterion to *maximise*, batched over leading axes: log det, -trace(M^-1), lambda_min.

    A singular information matrix scores -inf (D, A) or 0 (E).
    """
    info = np.asarray(information)
    if criterion == "E":
        return np.maximum(np.linalg.eigvalsh(info)[..., 0], 0.0)
    sign, logdet = np.linalg.slogdet(info)  # five times faster than eigenvalues
    ok = (sign > 0) & np.isfinite(logdet)
    if criterion == "D":
        return np.where(ok, logdet, -np.inf)
    with np.errstate(all="ignore"):
        eye = np.broadcast_to(np.eye(info.shape[-1]), info.shape)
        inv = np.linalg.solve(np.where(ok[..., None, None], info, eye), eye)
        tr = np.einsum("...ii->...", inv)
    return np.where(ok & (tr > 0), -tr, -np.inf)


@dataclass(frozen=True)
class Refinement:
    joints: FloatArray
    placement: FloatArray
    tool_point: FloatArray
    value: float
    status: str
    iterations: int


def refine(
    model: CalibrationModel,
    pair: PointInstrument,
    joints: FloatArray,
    criterion: str,
    limits: FloatArray,
    *,
    placement_bounds: FloatArray | None = None,
    tool_bounds: FloatArray | None = None,
    max_iter: int = 3000,
    equal_variance: float | None = None,
    time_limit_s: float | None = None,
) -> Refinement:
    """Ipopt on the chosen poses' joints (and optionally X_c1, Y_c1, Z_c1 and X_t, Y_t, Z_t)."""
    if criterion == "E":
        raise InvalidInput("refine", "the E-criterion is not smooth; refine only D or A designs")
    n, dof = joints.shape
    q = ca.SX.sym("q", n, dof)
    nfull = len(model.names)
    full0 = model.full_nominal
    xyz = ca.SX.sym("placement", 3)
    tool = ca.SX.sym("tool", 3)
    nl = 5 * model.robot.dof
    full = ca.vertcat(ca.DM(full0[:nl]), xyz, ca.DM(full0[nl + 3 : nl + 6]), tool)
    assert full.shape[0] == nfull
    scale = ca.DM(column_scales(model.identify))
    info = ca.SX.zeros(len(model.identify), len(model.identify))
    sight: list[ca.SX] = []
    for i in range(n):
        qi = q[i, :].T
        p = model.functions["position"](qi, full)
        jac = model.functions["jacobian"](qi, full) / ca.repmat(scale.T, 3, 1)
        cov = pair.symbolic_covariance(p)
        if equal_variance is not None:
            cov = equal_variance * ca.DM.eye(3)
        info += jac.T @ ca.inv(cov) @ jac
        sight += pair.sight_rules(p)
    obj = -_log_det(info) if criterion == "D" else _trace_inverse(info)
    x = ca.vertcat(ca.vec(q), xyz, tool)
    g = ca.vertcat(*sight)
    x0 = np.concatenate([joints.ravel(order="F"), full0[nl : nl + 3], full0[nl + 6 :]])
    lbx = np.concatenate([np.repeat(limits[:, 0], n), _lo(placement_bounds, full0[nl : nl + 3])])
    ubx = np.concatenate([np.repeat(limits[:, 1], n), _hi(placement_bounds, full0[nl : nl + 3])])
    lbx = np.concatenate([lbx, _lo(tool_bounds, full0[nl + 6 :])])
    ubx = np.concatenate([ubx, _hi(tool_bounds, full0[nl + 6 :])])
    solver = ca.nlpsol(
        "pose_refine",
        "ipopt",
        {"x": x, "f": obj, "g": g},
        {
            "print_time": False,
            "error_on_fail": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter,
            **({} if time_limit_s is None else {"ipopt.max_wall_time": max(time_limit_s, 0.01)}),
            # L-BFGS: the exact Hessian of a log-determinant over many poses costs more to
            # build than the extra iterations.
            "ipopt.hessian_approximation": "limited-memory",
        },
    )
    r = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=np.inf)
    stats = solver.stats()
    # Ipopt relaxes bounds by 1e-8; the answer is projected back inside them.
    xo = np.clip(np.asarray(r["x"]).ravel(), lbx, ubx)
    qo = xo[: n * dof].reshape(n, dof, order="F")
    return Refinement(
        qo,
        xo[n * dof : n * dof + 3],
        xo[n * dof + 3 :],
        -float(r["f"]),
        str(stats.get("return_status", "unknown")),
        int(stats.get("iter_count", 0)),
    )


def _lo(bounds: FloatArray | None, x0: FloatArray) -> FloatArray:
    return x0 if bounds is None else np.asarray(bounds, dtype=float)[:, 0]


def _hi(bounds: FloatArray | None, x0: FloatArray) -> FloatArray:
    return x0 if bounds is None else np.asarray(bounds, dtype=float)[:, 1]


def _cholesky(m: ca.SX) -> list[list[ca.SX]]:
    k = m.shape[0]
    low = [[ca.SX(0) for _ in range(k)] for _ in range(k)]
    for j in range(k):
        s = m[j, j] - sum(low[j][t] ** 2 for t in range(j))
        low[j][j] = ca.sqrt(s)
        for i in range(j + 1, k):
            low[i][j] = (m[i, j] - sum(low[i][t] * low[j][t] for t in range(j))) / low[j][j]
    return low


def _log_det(m: ca.SX) -> ca.SX:
    low = _cholesky(m)
    return 2 * sum(ca.log(low[j][j]) for j in range(m.shape[0]))


def _trace_inverse(m: ca.SX) -> ca.SX:
    """``trace(M^-1) = |L^-1|_F^2`` by forward substitution on the Cholesky factor."""
    low = _cholesky(m)
    k = m.shape[0]
    total = ca.SX(0)
    for c in range(k):
        y = [ca.SX(0)] * k
        for i in range(k):
            rhs = (1.0 if i == c else 0.0) - sum(low[i][t] * y[t] for t in range(i))
            y[i] = rhs / low[i][i]
        total += sum(v**2 for v in y)
    return total


@dataclass(frozen=True)
class PoseDesign:
    criterion: str
    n: int
    chosen: FloatArray  # indices into the pool
    joints: FloatArray  # final poses (rad)
    points: FloatArray  # their tool points in R_f
    model: CalibrationModel  # the model with the placement and tool used
    relaxation: Relaxation | None  # None when the conic solver failed or ran out of time
    steps: dict[str, float]  # criterion value after rounding, exchange, refinement
    final: float  # criterion value of the answer (pool designs: the exchanged one)
    gap: float | None  # relaxation bound minus the exchanged design's value (>= 0)
    refinement: Refinement | None
    #: "optimal", "time_limit", "no_bound" (the relaxation failed) or "not_certified" (it
    #: ended short of its optimum: the bound holds, the gap may not be closed)
    status: str = "optimal"
    message: str = ""
    not_visible: int = 0  # candidates the theodolites cannot see
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def placement(self) -> FloatArray:
        """X_c1, Y_c1, Z_c1 used (mm)."""
        return np.asarray(self.model.placement[:3])

    @property
    def tool_point(self) -> FloatArray:
        """X_t, Y_t, Z_t used (mm)."""
        return np.asarray(self.model.tool_point)


def _check_identifiable(info: FloatArray, names: tuple[str, ...]) -> None:
    """Refuse a design no subset of the candidates can make: the information of all of them
    together (thesis 6.7's normal matrix) must be finite and of full rank, else some
    parameter combination is invisible to every pose (a planar robot's tool on its joint
    axis, say) and every criterion is infinite."""
    total = info.sum(axis=0)
    if not np.all(np.isfinite(total)):
        raise InvalidInput("candidates", "the candidates' information is not finite")
    scale = 1.0 / np.sqrt(np.maximum(np.diag(total), 1e-300))
    w, v = np.linalg.eigh(total * np.outer(scale, scale))
    if w.min() <= 1e-10 * max(float(w.max()), 1e-300):
        worst = v[:, 0]
        involved = [names[i] for i in np.argsort(-np.abs(worst)) if abs(worst[i]) > 0.1][:4]
        raise InvalidInput(
            "parameters",
            f"no choice of these candidate poses identifies every parameter: the "
            f"combination of {involved} is invisible to all of them; identify fewer "
            "parameters, or move the tool point or the candidates",
        )


def design_poses(
    model: CalibrationModel,
    pair: PointInstrument,
    candidates: FloatArray,
    n: int,
    criterion: str = "D",
    *,
    limits: FloatArray | None = None,
    refine_joints: bool = True,
    placement_bounds: FloatArray | None = None,
    tool_bounds: FloatArray | None = None,
    solver: str | None = None,
    weighting: str = "triangulation",
    time_limit_s: float | None = None,
) -> PoseDesign:
    """Choose ``n`` poses from ``candidates`` (K, dof) for the ``criterion`` (see module)."""
    if criterion not in CRITERIA:
        raise InvalidInput("criterion", f"must be one of {list(CRITERIA)}")
    clock = {}
    t0 = time.perf_counter()
    pl = pool(model, pair, candidates, weighting)
    clock["pool"] = time.perf_counter() - t0
    k = len(model.identify)
    if n > pl.joints.shape[0]:
        raise InvalidInput("poses", f"only {pl.joints.shape[0]} candidates are visible; asked {n}")
    if 3 * n < k:
        raise InvalidInput("poses", f"{k} parameters need at least {-(-k // 3)} poses")
    _check_identifiable(pl.information, model.identify)
    deadline = None if time_limit_s is None else time.monotonic() + time_limit_s
    # Every product below is small (k x k against k x 3K): OpenBLAS's threads cost more than
    # they bring, three times on two cores.
    with threadpool_limits(limits=1, user_api="blas"):
        rel, status, message, chosen, converged, steps = _choose(
            pl, n, criterion, solver, deadline, clock
        )
    if not converged and status == "optimal":
        status, message = "time_limit", "the exchange stopped at the time limit"
    exchanged = steps["exchanged"]
    joints, placement, tool = pl.joints[chosen], model.placement[:3], model.tool_point
    ref = None
    if refine_joints and criterion != "E":
        t0 = time.perf_counter()
        lim = np.tile([-np.pi, np.pi], (model.robot.dof, 1)) if limits is None else limits
        ref = refine(
            model,
            pair,
            joints,
            criterion,
            lim,
            placement_bounds=placement_bounds,
            tool_bounds=tool_bounds,
            equal_variance=pl.mean_variance if weighting == "equal" else None,
            time_limit_s=_left(deadline),
        )
        if ref.status == "Maximum_WallTime_Exceeded" and status == "optimal":
            status, message = "time_limit", "the refinement stopped at the time limit"
        clock["refinement"] = time.perf_counter() - t0
        steps["refined"] = ref.value
        if steps["refined"] > exchanged and _admissible(model, pair, ref, lim):
            joints, placement, tool = ref.joints, ref.placement, ref.tool_point
        else:
            steps["refined"] = exchanged  # the refinement's end point was kept out
    final_model = model.moved(placement, tool)
    points = final_model.positions(joints)
    return PoseDesign(
        criterion=criterion,
        n=n,
        chosen=chosen,
        joints=joints,
        points=points,
        model=final_model,
        relaxation=rel,
        steps=steps,
        final=max(steps.values()) if ref is not None else exchanged,
        gap=None if rel is None else max(rel.bound - exchanged, 0.0),
        refinement=ref,
        not_visible=pl.dropped,
        status=status,
        message=message,
        timings_s=clock,
    )


def _choose(
    pl: Pool,
    n: int,
    criterion: str,
    solver: str | None,
    deadline: float | None,
    clock: dict[str, float],
) -> tuple[Relaxation | None, str, str, FloatArray, bool, dict[str, float]]:
    """Relaxation, rounding, greedy and exchange (steps 1 and 2 of the module docstring)."""
    status, message = "optimal", ""
    t0 = time.perf_counter()
    try:
        rel = relax(pl.factors, n, criterion, solver=solver, deadline=deadline)
        rounded = np.argsort(-rel.weights, kind="stable")[:n]
        if rel.status == "time_limit":
            status, message = "time_limit", "the relaxation stopped at the time limit"
        elif rel.status != "optimal":  # a valid bound, but not the relaxation's optimum
            status = "not_certified"
            message = (
                f"the relaxation ended {rel.status}: its bound holds, but the design is not "
                "proven optimal"
            )
    except SolverError as exc:
        # No bound: the exchange starts from the greedy design and the n poses of largest
        # information instead.
        rel, status, message = None, "no_bound", str(exc)
        rounded = np.argsort(-np.einsum("kii->k", pl.information), kind="stable")[:n]
    clock["relaxation"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps = {"rounded": float(value(pl.information[rounded].sum(0), criterion))}
    chosen, converged, greedy_value = _exchange(pl, rounded, n, criterion, deadline)
    if np.isfinite(greedy_value):
        steps["greedy"] = greedy_value
    steps["exchanged"] = float(value(pl.information[chosen].sum(0), criterion))
    clock["exchange"] = time.perf_counter() - t0
    return rel, status, message, chosen, converged, steps


def _exchange(
    pl: Pool, rounded: FloatArray, n: int, criterion: str, deadline: float | None
) -> tuple[FloatArray, bool, float]:
    """The better of the rounded and the greedy start, each exchanged to a local optimum.

    Returns the design, whether every exchange converged, and the greedy design's value.
    """

    def crit(m: FloatArray) -> FloatArray:
        return value(m, criterion)

    if criterion == "E":
        start, done = greedy_e(pl.information, n, crit, deadline, factors=pl.factors)
        ends = [
            fedorov_e(pl.information, s, crit, deadline=deadline, factors=pl.factors)
            for s in (rounded, start)
        ]
    else:
        # D and A in parameters scaled to unit mean information: log det shifts by a
        # constant and trace(M^-1) = trace(S^2 M'^-1) exactly, and the updates keep their
        # accuracy on a pool whose parameters differ by orders of magnitude.
        scale = unit_scales(np.sum(pl.factors**2, axis=2))
        factors = pl.factors * scale[None, :, None]
        weight = scale**2
        start, done = greedy(factors, n, criterion, weight, deadline)
        ends = []
        for s in (rounded, start):
            if len(s) == n:
                chosen, _, ok = best_swap(factors, s, criterion, weight, deadline=deadline)
                ends.append((chosen, ok))
    # pose indices, whatever a search cut short by the deadline hands back (an empty
    # design comes as a float array)
    start = np.asarray(start, dtype=np.intp)
    ends = [(np.asarray(c, dtype=np.intp), ok) for c, ok in ends]
    greedy_value = (
        float(value(pl.information[start].sum(0), criterion)) if len(start) == n else -np.inf
    )
    if not ends:  # the deadline passed before the greedy design was complete
        return np.asarray(rounded, dtype=np.intp), False, greedy_value
    vals = [float(value(pl.information[c].sum(0), criterion)) for c, _ in ends]
    best = int(np.argmax(vals))
    return ends[best][0], bool(done and all(ok for _, ok in ends)), greedy_value


def _left(deadline: float | None) -> float | None:
    return None if deadline is None else deadline - time.monotonic()


def _admissible(
    model: CalibrationModel, pair: PointInstrument, ref: Refinement, limits: FloatArray
) -> bool:
    """The refined poses are inside the joint limits and seen by both theodolites."""
    moved = model.moved(ref.placement, ref.tool_point)
    inside = np.all(ref.joints >= limits[:, 0] - 1e-9) and np.all(ref.joints <= limits[:, 1] + 1e-9)
    return bool(inside and pair.visibility(moved.positions(ref.joints)).all())
