"""Inverse kinematics of a misaligned robot: damped Newton from the ideal's closed form.

Seed 003 chapter III.A: with misalignments the joint equations lose their explicit solution,
so the thesis seeds a numerical search with the ideal robot's inverse equations.  Here the
search is a Levenberg-Marquardt (damped Gauss-Newton) iteration on the tool's residual,
batched over many targets, with exact Jacobians by automatic differentiation and joint
limits as a box the iterates are projected into.  It converges quadratically from the
closed-form seed, so a target is met to 1e-10 mm in a handful of iterations.

The residual is the tool position error (mm) and, for robots of six or more joints, the
orientation error ``w`` with ``[w]x = (R*^T R - R^T R*) / 2`` scaled by the robot's reach
(so both parts are in mm).  A robot of fewer joints is solved for the tool point.

Every target gets a status:

* ``solved`` — met within the tolerances, in the requested configuration;
* ``singular`` — the Jacobian has lost rank at the answer (relative singular value below
  ``singular_tol``: the z axis of seed 003 Fig. III.2, a stretched elbow, an aligned wrist),
  so nearby targets have far-apart joints; the joints are given only if the target was met;
* ``unreachable`` — not met, and either outside the ideal robot's reach or, from every
  start of a joint-space multistart, ending where the residual's gradient vanishes at a
  nonzero residual (the closest the robot gets);
* ``outside_limits`` — not met inside the joint limits;
* ``configuration_changed`` — met only in another configuration than the one asked for;
* ``not_converged`` — none of the above explains it.

Every other status comes without joints: never a pose that misses the target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.kinematics.closed_form import Family, configuration_measures, family_of, solve
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Robot

STATUSES = (
    "solved",
    "singular",
    "unreachable",
    "outside_limits",
    "configuration_changed",
    "not_converged",
)
FLAGS = ("arm", "elbow", "wrist")


@dataclass(frozen=True)
class InverseKinematics:
    """Joints per target (rad or mm; NaN rows where ``found`` is false) and diagnostics."""

    joints: FloatArray  # (N, dof)
    status: list[str]
    iterations: FloatArray  # (N,) Newton iterations
    position_error: FloatArray  # (N,) mm
    orientation_error: FloatArray  # (N,) rad (0 for position-only robots)
    condition: FloatArray  # (N,) smallest / largest singular value of the scaled Jacobian
    configuration: FloatArray  # (N, 3) the (arm, elbow, wrist) flags of the answer
    seeded_by: str  # "closed form (<family>)", "initial joints" or "zero joints", + multistart
    family: str | None = None  # the closed-form family whose configuration is enforced

    @property
    def found(self) -> FloatArray:
        """Targets that came with joints."""
        return np.all(np.isfinite(self.joints), axis=1)


@lru_cache(maxsize=16)
def _residual_function(robot: Robot, full_pose: bool, family: str | None) -> ca.Function:
    q = ca.SX.sym("q", robot.dof)
    p = ca.SX.sym("p", 5 * robot.dof)
    target = ca.SX.sym("target", 12)  # R* column-major, then p*
    t = robot.symbolic(q, p)
    pos_err = t[:3, 3] - target[9:]
    if full_pose:
        # R - R* (all nine entries), not the skew part of R*^T R: that vanishes at a half
        # turn too, so a pose 180 degrees off looked met.  |R - R*|_F = 2 sqrt(2) sin(a/2)
        # for the angle a of R*^T R, zero only at R = R*.
        d = t[:3, :3] - ca.reshape(target[:9], 3, 3)
        res = ca.vertcat(pos_err, _reach(robot) / math.sqrt(2.0) * ca.reshape(d, 9, 1))
    else:
        res = pos_err
    flags = configuration_measures(family, robot, q, p) if family else ca.SX.ones(3)
    return ca.Function(
        "ik_residual",
        [q, p, target],
        [ca.densify(res), ca.densify(ca.jacobian(res, q)), ca.densify(flags)],
    )


def configuration_of(robot: Robot, q: FloatArray) -> FloatArray | None:
    """The (arm, elbow, wrist) flags (+1 / -1) of the pose ``q``, or ``None`` for a robot
    without a closed-form family (:mod:`optim.kinematics.closed_form` defines them)."""
    fam = family_of(robot)
    if fam is None:
        return None
    fn = _residual_function(robot, robot.dof >= 6, fam.name)
    rows = np.zeros((1, 12))
    meas = evaluate_rows(fn, robot._q(q)[None], robot.nominal_parameters[None], rows)[2]
    return np.where(meas[0] >= 0, 1.0, -1.0)


def _reach(robot: Robot) -> float:
    """A length that makes orientation residuals comparable with positions (mm)."""
    return max(1.0, float(sum(abs(link.a) + abs(link.d) for link in robot.links)))


def _flag(value: int | FloatArray, n: int, name: str) -> FloatArray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isin(arr, (-1.0, 1.0))):
        raise InvalidInput(f"configuration.{name}", "must be +1 or -1")
    return arr


def _targets(robot: Robot, targets: FloatArray, full_pose: bool) -> tuple[FloatArray, FloatArray]:
    """World targets as ``(N, 12)`` rows for the residual, and as given for the seed."""
    t = np.asarray(targets, dtype=float)
    if full_pose:
        if t.ndim == 2 and t.shape == (4, 4):
            t = t[None]
        if t.ndim != 3 or t.shape[1:] != (4, 4):
            raise InvalidInput("targets", "a robot of six or more joints needs 4x4 poses")
        rows = np.concatenate([t[:, :3, :3].transpose(0, 2, 1).reshape(-1, 9), t[:, :3, 3]], 1)
    else:
        if t.ndim == 3 and t.shape[1:] == (4, 4):
            t = t[:, :3, 3]
        t = np.atleast_2d(t)
        if t.shape[1] != 3:
            raise InvalidInput("targets", "needs points (x, y, z) in mm")
        rows = np.concatenate([np.tile(np.eye(3).ravel(), (t.shape[0], 1)), t], axis=1)
    if not np.all(np.isfinite(rows)):
        raise InvalidInput("targets", "must be finite numbers")
    return rows, t


def inverse_kinematics(
    robot: Robot,
    targets: FloatArray,
    *,
    arm: int | FloatArray = 1,
    elbow: int | FloatArray = 1,
    wrist: int | FloatArray = 1,
    initial: FloatArray | None = None,
    limits: FloatArray | None = None,
    tol_mm: float = 1e-10,
    tol_rad: float = 1e-13,
    max_iter: int = 100,
    singular_tol: float = 1e-7,
) -> InverseKinematics:
    """Joint values that put ``robot``'s tool at each target.

    ``targets`` are world 4x4 poses (robots of six or more joints) or points (fewer).  The
    seed is the closed form of the robot's ideal in the configuration ``arm, elbow, wrist``
    (each +1 or -1, one for all targets or one per target; see
    :mod:`optim.kinematics.closed_form`), ``initial`` joints when given, or zero joints for
    a robot without a closed-form family.  Without ``initial``, targets the seed does not
    lead to get a joint-space multistart (:data:`MULTISTART_ROUNDS`).  The configuration is
    enforced only for a robot with a family.  ``limits`` is ``(dof, 2)`` [low, high].
    """
    full_pose = robot.dof >= 6
    rows, given = _targets(robot, targets, full_pose)
    n = rows.shape[0]
    fam = family_of(robot)
    flags = np.stack(
        [_flag(v, n, k) for v, k in zip((arm, elbow, wrist), FLAGS, strict=True)], axis=1
    )
    lo, hi = _limits(robot, limits)
    q0 = None
    if initial is not None:
        q0 = np.broadcast_to(np.asarray(initial, dtype=float), (n, robot.dof)).copy()
        if not np.all(np.isfinite(q0)):
            raise InvalidInput("initial", "must be finite numbers")
    tols = (tol_mm, tol_rad, max_iter, singular_tol)
    blocks = []
    for start in range(0, n, BLOCK):  # the deadline is checked between blocks too
        if start:
            budget.check("inverse kinematics", "targets")
        sl = slice(start, start + BLOCK)
        block_q0 = None if q0 is None else q0[sl]
        blocks.append(_solve_block(robot, rows[sl], given[sl], flags[sl], block_q0, lo, hi, tols))
    if q0 is not None:
        seeded_by = "initial joints"
    elif fam is not None:
        seeded_by = f"closed form ({fam.name})"
    else:
        seeded_by = "zero joints"
    retried = sum(b.retried for b in blocks)
    if retried:
        seeded_by += f", then a joint-space multistart for {retried} target(s)"
    return joined([b.answer for b in blocks], seeded_by)


#: Targets solved at once: a block's closed-form seeds and Newton steps are batched, and the
#: request's deadline is checked between blocks (10,001 path samples took 1.6 s in one go).
BLOCK = 1024


@dataclass(frozen=True)
class _Block:
    answer: InverseKinematics
    retried: int  # targets the multistart took over


def joined(parts: list[InverseKinematics], seeded_by: str) -> InverseKinematics:
    """Consecutive target sets' answers as one."""
    return InverseKinematics(
        joints=np.vstack([p.joints for p in parts]),
        status=[s for p in parts for s in p.status],
        iterations=np.concatenate([p.iterations for p in parts]),
        position_error=np.concatenate([p.position_error for p in parts]),
        orientation_error=np.concatenate([p.orientation_error for p in parts]),
        condition=np.concatenate([p.condition for p in parts]),
        configuration=np.vstack([p.configuration for p in parts]),
        seeded_by=seeded_by,
        family=parts[0].family if parts else None,
    )


def _solve_block(robot, rows, given, flags, q0, lo, hi, tols) -> _Block:
    """One block of targets (:func:`inverse_kinematics`'s work, checked inputs)."""
    tol_mm, tol_rad, max_iter, singular_tol = tols
    full_pose = robot.dof >= 6
    n = rows.shape[0]
    fam = family_of(robot)
    reachable = np.ones(n, dtype=bool)
    if q0 is not None:
        q = q0.copy()
    elif fam is not None:
        q, reachable = _seed(robot, fam, given, flags)
    else:
        q = np.zeros((n, robot.dof))
    q = np.clip(q, lo, hi)
    fn = _residual_function(robot, full_pose, fam.name if fam else None)
    p = np.tile(robot.nominal_parameters, (n, 1))
    reach = _reach(robot)

    def unmet(r: FloatArray) -> FloatArray:
        pos, ori = _errors(r, reach, full_pose)
        return (pos > tol_mm) | (ori > tol_rad)

    q, res, jac, meas, iters = _damped_newton(fn, q, p, rows, lo, hi, unmet, max_iter)
    pos, ori = _errors(res, reach, full_pose)
    met = (pos <= tol_mm) & (ori <= tol_rad)
    retried = 0
    if q0 is None and not met.all():
        # the seed did not lead there: a joint-space multistart for the targets it missed
        miss = np.flatnonzero(~met)
        ms = _multistart(fn, robot, rows[miss], lo, hi, unmet, max_iter, flags[miss], fam)
        q[miss], res[miss], jac[miss], meas[miss] = ms.q, ms.res, ms.jac, ms.meas
        iters[miss] += ms.iterations
        reachable[miss] &= ~ms.stalled
        retried = miss.size
        pos, ori = _errors(res, reach, full_pose)
        met = (pos <= tol_mm) & (ori <= tol_rad)
    sv = np.linalg.svd(jac, compute_uv=False)
    cond = sv[:, -1] / np.maximum(sv[:, 0], 1e-300)
    got = np.where(meas >= 0, 1.0, -1.0)
    same = np.all(got == flags, axis=1) if fam is not None else np.ones(n, dtype=bool)
    revolute = np.array([link.type == "revolute" for link in robot.links])
    q = _wrap_into(q, lo, hi, revolute)
    at_limit = np.any(np.isclose(q, lo) | np.isclose(q, hi), axis=1)
    status = [
        _status(*flags_i)
        for flags_i in zip(met, cond < singular_tol, same, reachable, at_limit, strict=True)
    ]
    found = met & np.isin(status, ("solved", "singular"))
    joints = np.where(found[:, None], q, np.nan)
    answer = InverseKinematics(
        joints, status, iters, pos, ori, cond, got, "", fam.name if fam else None
    )
    return _Block(answer, retried)


def _damped_newton(fn, q, p, rows, lo, hi, unmet, max_iter):
    """Levenberg-Marquardt, batched: each target keeps its own damping ``mu`` (Marquardt's
    diagonal scaling), a step is kept only if it lowers that target's residual, and the
    iterates are projected into the joint limits."""
    res, jac, meas = evaluate_rows(fn, q, p, rows)
    jac = np.swapaxes(jac, 1, 2)  # (N, n_res, dof)
    n, dof = q.shape
    mu = np.full(n, 1e-8)
    iters = np.zeros(n)
    active = unmet(res)
    for _ in range(max_iter):
        if not active.any():
            break
        budget.check("inverse kinematics", "targets")
        idx = np.flatnonzero(active)
        j, r = jac[idx], res[idx]
        jt = np.swapaxes(j, 1, 2)
        jtj = jt @ j
        scale = np.einsum("nii->ni", jtj) + 1e-12
        lhs = jtj + (mu[idx, None] * scale)[:, :, None] * np.eye(dof)
        step = -np.linalg.solve(lhs, jt @ r[:, :, None])[:, :, 0]
        q_new = np.clip(q[idx] + step, lo, hi)
        r_new, j_new, m_new = evaluate_rows(fn, q_new, p[idx], rows[idx])
        better = np.einsum("ni,ni->n", r_new, r_new) < np.einsum("ni,ni->n", r, r)
        keep = idx[better]
        q[keep], res[keep], meas[keep] = q_new[better], r_new[better], m_new[better]
        jac[keep] = np.swapaxes(j_new[better], 1, 2)
        mu[keep] = np.maximum(mu[keep] / 10.0, 1e-12)
        mu[idx[~better]] *= 10.0
        iters[idx] += 1
        active = unmet(res) & (mu < 1e12)
    return q, res, jac, meas, iters


@dataclass(frozen=True)
class _Multistart:
    q: FloatArray
    res: FloatArray
    jac: FloatArray
    meas: FloatArray
    iterations: FloatArray
    stalled: FloatArray  # every start ended where the residual's gradient vanishes, unmet


#: Starts per target in each round of the joint-space multistart (a target leaves once met).
MULTISTART_ROUNDS = (8, 24)


def _multistart(fn, robot, rows, lo, hi, unmet, max_iter, flags, fam) -> _Multistart:
    """Damped Newton from Sobol points of the joint box (revolute joints over a turn where
    unlimited, prismatic ones over the robot's reach) for targets no seed met.

    A target takes the first met start in its requested configuration, else any met one,
    else the start with the smallest residual.  A target no start met is ``stalled``
    (unreachable) when :func:`_closest_approach` confirms, from its best three ends, that
    the distance it stopped at is the residual's minimum.
    """
    from scipy.stats import qmc

    n, dof = rows.shape[0], robot.dof
    revolute = np.array([link.type == "revolute" for link in robot.links])
    reach = _reach(robot)
    box_lo = np.where(np.isfinite(lo), lo, np.where(revolute, -math.pi, -reach))
    box_hi = np.where(np.isfinite(hi), hi, np.where(revolute, math.pi, reach))
    unit = qmc.Sobol(d=dof, scramble=True, seed=0).random(sum(MULTISTART_ROUNDS))
    seeds = box_lo + unit * (box_hi - box_lo)
    n_res = fn.size1_out(0)
    q_out, res_out = np.zeros((n, dof)), np.zeros((n, n_res))
    jac_out, meas_out = np.zeros((n, n_res, dof)), np.zeros((n, fn.size1_out(2)))
    score = np.full(n, np.inf)  # 0: met in its configuration, 1: met, 2 + |r|: unmet
    stalled = np.zeros(n, dtype=bool)
    iterations = np.zeros(n)
    todo = np.arange(n)
    used = 0
    last = None
    for k in MULTISTART_ROUNDS:
        if todo.size == 0:
            break
        idx = np.repeat(todo, k)
        q0 = np.tile(seeds[used : used + k], (todo.size, 1))
        used += k
        p = np.tile(robot.nominal_parameters, (idx.size, 1))
        q, res, jac, meas, its = _damped_newton(fn, q0, p, rows[idx], lo, hi, unmet, max_iter)
        iterations[todo] += its.reshape(todo.size, k).sum(axis=1)
        miss = unmet(res)
        same = np.ones(idx.size, dtype=bool)
        if fam is not None:
            same = np.all(np.where(meas >= 0, 1.0, -1.0) == flags[idx], axis=1)
        cand = np.where(miss, 2.0 + np.linalg.norm(res, axis=1), np.where(same, 0.0, 1.0))
        pick = cand.reshape(todo.size, k).argmin(axis=1)
        rows_of = np.arange(todo.size) * k + pick
        better = cand[rows_of] < score[todo]
        upd, src = todo[better], rows_of[better]
        score[upd] = cand[src]
        q_out[upd], res_out[upd], jac_out[upd], meas_out[upd] = (
            q[src],
            res[src],
            jac[src],
            meas[src],
        )
        last = (todo, q, cand.reshape(todo.size, k), k)
        todo = todo[score[todo] > 0.0]
    if last is not None:
        # the targets no start met: is the least-squares distance at a minimum?
        tried, q_end, cands, k = last
        for row, t in enumerate(tried):
            if score[t] >= 2.0:
                budget.check("inverse kinematics", "targets")
                ends = q_end[row * k + np.argsort(cands[row])[:3]]
                stalled[t] = _closest_approach(fn, robot, rows[t], ends, lo, hi)
    return _Multistart(q_out, res_out, jac_out, meas_out, iterations, stalled & (score >= 2.0))


def _closest_approach(fn, robot, row, starts, lo, hi) -> bool:
    """Whether the target is out of reach: from at least two of ``starts`` a trust-region
    least squares (scipy's ``trf``, exact Jacobian) ends where the residual's gradient has
    vanished (relative to ``|J| |r|``) at the same nonzero distance (within 1e-6): the
    closest the robot gets.  An unreachable target was once called not converged."""
    from scipy.optimize import least_squares

    p = robot.nominal_parameters[None]

    def fun(q: FloatArray) -> FloatArray:
        return evaluate_rows(fn, q[None], p, row[None])[0][0]

    def jac(q: FloatArray) -> FloatArray:
        return evaluate_rows(fn, q[None], p, row[None])[1][0].T

    bounds = (np.where(np.isfinite(lo), lo, -np.inf), np.where(np.isfinite(hi), hi, np.inf))
    dists = []
    for q0 in starts:
        r = least_squares(
            fun, np.clip(q0, *bounds), jac=jac, bounds=bounds, method="trf",
            gtol=1e-12, xtol=1e-15, ftol=1e-15, max_nfev=300,
        )  # fmt: skip
        if np.any(np.isclose(r.x, bounds[0]) | np.isclose(r.x, bounds[1])):
            continue  # stopped by a joint limit: outside the limits, not out of reach
        dist = float(np.linalg.norm(r.fun))
        # the gradient J^T r against the size it would have with r along J's range:
        # near a closest approach on a singular pose it shrinks slowly, so 1e-4 relative
        scale = float(np.linalg.norm(r.jac)) * dist
        if r.status == 1 or (scale > 0 and r.optimality <= 1e-4 * scale):
            dists.append(dist)
    if len(dists) < 2 or min(dists) <= 1e-6:
        return False
    d = np.sort(dists)
    return bool(d[1] - d[0] <= 1e-6 * d[0])


def _poses(robot: Robot, q: FloatArray) -> FloatArray:
    """World 4x4 tool poses at many joint vectors."""
    p = np.tile(robot.nominal_parameters, (q.shape[0], 1))
    return np.swapaxes(evaluate_rows(robot.functions["fk"], q, p)[0], 1, 2)


def _seed(
    robot: Robot, fam: Family, given: FloatArray, flags: FloatArray, rounds: int = 3
) -> tuple[FloatArray, FloatArray]:
    """The ideal's closed form for targets corrected by the misalignments.

    With ``T_real(q) = T_ideal(q) C(q)`` and ``C`` slowly varying, the ideal robot is sent to
    ``T C(q_k)^-1`` to get ``q_{k+1}``: a fixed point that converges at the rate of the
    misalignments' size, so the Newton steps start very near the answer (and the ideal need
    not reach ``T`` itself, only the real robot does).
    """
    f0, f1, f2 = flags.T
    cf = solve(fam, given, f0, f1, f2)
    q, reachable = cf.joints, cf.reachable
    if robot is fam.ideal:
        return q, reachable
    for _ in range(rounds):
        real, ideal = _poses(robot, q), _poses(fam.ideal, q)
        if given.ndim == 3:
            corrected = given @ np.linalg.inv(np.linalg.inv(ideal) @ real)
        else:
            corrected = given + ideal[:, :3, 3] - real[:, :3, 3]
        cf = solve(fam, corrected, f0, f1, f2)
        q = np.where(cf.reachable[:, None], cf.joints, q)
        reachable = reachable | cf.reachable
    return q, reachable


def _limits(robot: Robot, limits: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    if limits is None:
        return np.full(robot.dof, -np.inf), np.full(robot.dof, np.inf)
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (robot.dof, 2) or np.any(lim[:, 0] > lim[:, 1]) or np.any(np.isnan(lim)):
        raise InvalidInput("joint_limits", f"needs {robot.dof} pairs [low, high], low <= high")
    return lim[:, 0], lim[:, 1]


def _errors(res: FloatArray, reach: float, full_pose: bool) -> tuple[FloatArray, FloatArray]:
    """Position error (mm) and orientation error angle (rad) from residual rows: the angle
    of ``R*^T R``, from ``|R - R*|_F = 2 sqrt(2) sin(angle / 2)``."""
    pos = np.linalg.norm(res[:, :3], axis=1)
    if not full_pose:
        return pos, np.zeros(res.shape[0])
    half_chord = np.linalg.norm(res[:, 3:], axis=1) / (2.0 * reach)  # sin(angle / 2)
    return pos, 2.0 * np.arcsin(np.clip(half_chord, 0.0, 1.0))


def _wrap_into(q: FloatArray, lo: FloatArray, hi: FloatArray, revolute: FloatArray) -> FloatArray:
    """Revolute joints by whole turns into [lo, lo + 2 pi) (or (-pi, pi] without limits)."""
    base = np.where(np.isfinite(lo), lo, -math.pi)
    turned = base + (q - base) % (2 * math.pi)
    turned = np.where(np.isfinite(lo), turned, (q + math.pi) % (2 * math.pi) - math.pi)
    return np.where(revolute, turned, q)


def _status(met, singular, same, reachable, at_limit) -> str:
    if met:
        return "singular" if singular else ("solved" if same else "configuration_changed")
    if not reachable:
        return "unreachable"
    if singular:
        return "singular"
    return "outside_limits" if at_limit else "not_converged"
