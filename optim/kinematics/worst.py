"""The largest position error a set of misalignments causes over the joint space.

Maximises ``|E(q) p|^2`` (seed 003 IV.A's error matrix applied to the tool point) over
joint values inside their limits with Ipopt from a seeded Sobol multistart, and reports
where the maximum occurs.  A global search: the best of the starts, every start counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.stats import qmc

from caldoe.optim import budget
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Robot


@dataclass(frozen=True)
class WorkspaceMaximum:
    value: float  # mm
    joints: FloatArray  # where it occurs (rad / mm)
    starts: int
    converged: int
    status: str


def workspace_maximum(
    robot: Robot,
    delta_p: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    *,
    starts: int = 16,
    seed: int = 0,
) -> WorkspaceMaximum:
    """``max_q |sum_m dT/dp_m Delta p_m applied to the tool point|`` for ``lower <= q <= upper``."""
    q = ca.SX.sym("q", robot.dof)
    p = ca.SX.sym("p", 5 * robot.dof)
    dp = ca.SX.sym("dp", 5 * robot.dof)
    pos = robot.symbolic(q, p)[:3, 3]
    err = ca.jacobian(pos, p) @ dp
    solver = ca.nlpsol(
        "worst",
        "ipopt",
        {"x": q, "p": ca.vertcat(p, dp), "f": -ca.dot(err, err)},
        {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": 200,
            "error_on_fail": False,
        },
    )
    par = np.concatenate([robot.nominal_parameters, np.asarray(delta_p, dtype=float)])
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    m = int(np.ceil(np.log2(max(starts, 2))))
    x0s = lo + qmc.Sobol(d=robot.dof, scramble=True, seed=seed).random_base2(m)[:starts] * (hi - lo)
    best_v, best_q, ok, ran = -1.0, x0s[0], 0, 0
    for x0 in x0s:
        if ran and budget.expired():  # the request's time is up: the best start so far
            break
        ran += 1
        r = solver(x0=x0, p=par, lbx=lower, ubx=upper)
        v = float(np.sqrt(max(-float(r["f"]), 0.0)))
        if solver.stats().get("success", False):
            ok += 1
            if v > best_v:
                best_v, best_q = v, np.asarray(r["x"].full()).ravel()
    status = "optimal" if ok else "not_converged"
    if ran < len(x0s):
        status = "time_limit"
    return WorkspaceMaximum(max(best_v, 0.0), best_q, ran, ok, status)
