"""The multistart of a design: its starts (the request's set-up, then space-filling
points), each solved by Ipopt or the SQP method, the Hessian measured on a new structure,
and the better of two methods' runs."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.design.constraints import is_feasible
from caldoe.optim.design.ipopt import (
    get_solver,
    get_sqp_solver,
    hessian_choice,
    infinity,
    record_hessian,
)
from caldoe.optim.design.multistart import sobol_points
from caldoe.optim.design.problem import (
    DesignNLP,
    build_nlp,
    objective_value,
    rule_values,
)
from caldoe.optim.design.results import StartOutcome
from caldoe.optim.design.settings import DesignSettings
from caldoe.optim.design.status import Status
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.studies.base import Study
from caldoe.optim.units import to_internal


@dataclass(frozen=True)
class Run:
    """One multistart by one method: its NLP (the layout its solutions are in), every
    start's outcome and solution, and why it stopped."""

    method: str
    hessian: str
    nlp: DesignNLP
    outcomes: list[StartOutcome]
    solutions: list[tuple[Status, float, Any, int]]
    iterations: int
    stop_reason: str

    @property
    def best(self) -> float | None:
        good = [v for st, v, _, _ in self.solutions if st.solved and math.isfinite(v)]
        return min(good) if good else None


def gauss_newton_rows(nlp: DesignNLP) -> DesignNLP:
    """The same design NLP with its epigraph in rows, for the SQP."""
    return build_nlp(replace(nlp.structure, epigraph="rows"))


def better_run(a: Run, b: Run, settings: DesignSettings) -> Run:
    """The run with the lower best objective, or, where the two agree within
    ``agree_rtol``, the one that took fewer iterations in all (an SQP iteration costs no
    more than an interior-point one).  Iterations, not seconds: the choice must not depend
    on how busy the machine was, so that every worker of a service makes the same one and
    answers a request alike."""
    if a.best is None or b.best is None:
        return a if b.best is None else b
    tol = settings.agree_rtol * max(abs(a.best), abs(b.best), 1e-300)
    if abs(a.best - b.best) > tol:
        return a if a.best < b.best else b
    return a if a.iterations <= b.iterations else b


def comparable_runs(a: Run, b: Run) -> bool:
    """Whether two runs say which method serves a structure: both ran to their own end
    (not the time limit) and one converged (an infeasible lab says nothing of it)."""
    cut = "the time limit was reached"
    return a.stop_reason != cut and b.stop_reason != cut and (a.best, b.best) != (None, None)


def multistart(
    study: Study,
    nlp: DesignNLP,
    method: str,
    settings: DesignSettings,
    starts: list[FloatArray],
    p: FloatArray,
    box_z: tuple[FloatArray, FloatArray],
    t_begin: float,
) -> Run:
    """Run the planned starts with one method until they agree (``settings.agree`` and
    ``agree_share``), the time limit passes, or every start has run."""
    lbz, ubz = box_z
    lbx = np.concatenate([lbz, np.zeros(nlp.n_t + nlp.n_zeta)])
    ubx = np.concatenate([ubz, np.full(nlp.n_t + nlp.n_zeta, infinity())])
    lbg, ubg = nlp.g_lower, np.minimum(nlp.g_upper, infinity())
    bounds_ = (lbx, ubx, lbg, ubg)
    hessian: str | None = "bfgs"
    solver: Any
    if method == "sqp":
        solver = get_sqp_solver(nlp, settings)
    else:
        hessian = hessian_choice(nlp, settings)
        solver = get_solver(nlp, settings, hessian or "exact")

    outcomes: list[StartOutcome] = []
    solutions: list[tuple[Status, float, Any, int]] = []
    iterations = 0
    stop_reason = "every start ran"
    measure_at = 1 if len(starts) > 1 else 0
    if settings.on_start is not None:  # the solver is built: the starts begin
        settings.on_start(0, len(starts), None, time.perf_counter() - t_begin)
    for i, z0 in enumerate(starts):
        start_api = api_setup(study, z0 * nlp.scale)
        if time.perf_counter() - t_begin > settings.time_limit_s or (outcomes and budget.expired()):
            outcomes.append(
                StartOutcome(
                    i, start_api, Status.TIME_LIMIT.value, "not started", None, None, 0, 0.0
                )
            )
            stop_reason = "the time limit was reached"
            continue
        x0 = initial_point(nlp, z0, p)
        if hessian is None and i == measure_at:
            # a new structure: measure both Hessians on a space-filling start (the user's
            # set-up, start 0, is often far off and slow for either)
            sol, hessian = measure_hessians(nlp, settings, x0, p, bounds_)
            solver = get_solver(nlp, settings, hessian)
        else:
            sol = solver.solve(x0, p, *bounds_)
        iterations += sol.iterations
        z = sol.x[: nlp.n_z]
        s = z * nlp.scale
        status = sol.status
        feasible = is_feasible(nlp, s, p, z, lbz, ubz)
        if status.solved and not feasible:
            status = Status.NOT_CONVERGED
        value = objective_value(nlp, s, p) if np.all(np.isfinite(s)) else float("nan")
        outcomes.append(
            StartOutcome(
                i,
                start_api,
                status.value,
                sol.solver_status,
                value if math.isfinite(value) else None,
                api_setup(study, s) if np.all(np.isfinite(s)) else None,
                sol.iterations,
                1000.0 * sol.time_s,
            )
        )
        solutions.append((status, value, sol, i))
        good = [v for st_, v, _, _ in solutions if st_.solved and math.isfinite(v)]
        best = min(good) if good else None
        if settings.on_start is not None:
            settings.on_start(i + 1, len(starts), best, time.perf_counter() - t_begin)
        if settings.agree and best is not None:
            agreeing = sum(
                1 for v in good if v - best <= settings.agree_rtol * max(abs(best), 1e-300)
            )
            share = agreeing / len(good)
            if agreeing >= settings.agree and share >= settings.agree_share and i + 1 < len(starts):
                stop_reason = (
                    f"{agreeing} of {len(good)} converged starts agree on the best objective "
                    f"within {settings.agree_rtol:g} (relative)"
                )
                break
    return Run(
        method,
        hessian or "exact",
        nlp,
        outcomes,
        solutions,
        iterations,
        stop_reason,
    )


def measure_hessians(
    nlp: DesignNLP,
    settings: DesignSettings,
    x0: FloatArray,
    p: FloatArray,
    bounds: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
) -> tuple[Any, str]:
    """Solve one start with the exact and the limited-memory Hessian (each twice: the first
    call of a solver pays its set-up, so the second is timed) and record, for the
    structure, the limited-memory one where it converges in half the time, else the exact
    one.  Returns the chosen Hessian's solution (the start's outcome) and the choice."""
    sols = {}
    for h in ("exact", "limited-memory"):
        solver = get_solver(nlp, settings, h)
        solver.solve(x0, p, *bounds)  # a solver's first call pays its set-up: not timed
        sols[h] = solver.solve(x0, p, *bounds)
    ok = {h: s for h, s in sols.items() if s.status.solved and math.isfinite(s.f)}
    # L-BFGS only when clearly faster: one start's time is a noisy measure, and the exact
    # Hessian's iteration count varies less from start to start.  The two may end in
    # different local optima; the multistart, not this choice, looks for the global one.
    if len(ok) == 2:
        faster = ok["limited-memory"].time_s < 0.5 * ok["exact"].time_s
        pick = "limited-memory" if faster else "exact"
    else:
        pick = next(iter(ok), "exact")
    record_hessian(nlp, pick)
    # the start's outcome is the chosen Hessian's, as on every later request: the first
    # request of a structure must not get another answer than the ones after it
    return sols[pick], pick


def api_setup(study: Study, s: FloatArray) -> dict[str, float]:
    return {v.name: float(s[i] / to_internal(v.unit)) for i, v in enumerate(study.setup)}


def n_domain(nlp: DesignNLP) -> int:
    return sum(1 for k in nlp.g_kinds if k == "domain")


def start_points(
    nlp: DesignNLP,
    p: FloatArray,
    z_init: FloatArray,
    lbz: FloatArray,
    ubz: FloatArray,
    settings: DesignSettings,
) -> list[FloatArray]:
    """The user's set-up (clipped to the box) first, then domain-feasible Sobol points."""
    n_dom = n_domain(nlp)
    starts = [np.clip(z_init, lbz, ubz)]
    need = settings.starts - 1
    if need <= 0:
        return starts
    cand = sobol_points(lbz, ubz, 8 * need + 8, settings.seed)
    with np.errstate(all="ignore"):
        ok = np.all(rule_values(nlp, cand * nlp.scale, p)[:, :n_dom] >= 0, axis=1)
    starts += list(cand[ok][:need])
    return starts


def initial_point(nlp: DesignNLP, z0: FloatArray, p: FloatArray) -> FloatArray:
    s0 = z0 * nlp.scale
    parts = [z0]
    if nlp.n_t:
        v = np.asarray(nlp.epigraph_init(s0, p).full()).ravel()
        if nlp.structure.epigraph == "split":
            parts += [np.maximum(v, 0.0) + 1e-3, np.maximum(-v, 0.0) + 1e-3]
        else:
            parts.append(np.abs(v) + 1e-3)
    if nlp.n_zeta:
        e = np.asarray(nlp.errors(s0, p).full()).ravel()
        w = p[nlp.param_layout["weights"]]
        zeta_scale = float(p[nlp.param_layout["zeta_scale"]][0])
        parts.append(np.array([1.01 * float(np.max(w * e)) / zeta_scale + 1e-9]))
    return np.concatenate(parts)


def failure_status(statuses: list[Status], n_starts: int) -> Status:
    if not statuses:
        return Status.TIME_LIMIT
    if all(s is Status.INFEASIBLE for s in statuses):
        return Status.INFEASIBLE
    if any(s is Status.TIME_LIMIT for s in statuses) or len(statuses) < n_starts:
        return Status.TIME_LIMIT
    if Status.INFEASIBLE in statuses:
        return Status.INFEASIBLE
    return Status.NOT_CONVERGED
