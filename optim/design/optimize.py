"""Design of experiments: the set-up that makes the estimation errors smallest.

Orchestrates a seeded multistart of the cached Ipopt solver of the study structure, then
reports the best set-up with its analysis, every start's outcome, the active constraints
with their multipliers (what a larger room or a finer instrument would buy) and an honest
status when the lab is infeasible or the solver does not converge.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from caldoe.optim import budget
from caldoe.optim.analysis import (
    Analysis,
    analyze,
    lab_vector,
    resolve_lab,
    resolve_setup,
    setup_vector,
    structure,
)
from caldoe.optim.chain import InputSource
from caldoe.optim.design.ipopt import (
    SQP_MAX_VARIABLES,
    get_solver,
    get_sqp_solver,
    hessian_choice,
    infinity,
    method_choice,
    record_hessian,
    record_method,
    sqp_serves,
)
from caldoe.optim.design.multistart import sobol_points
from caldoe.optim.design.problem import (
    DesignNLP,
    Structure,
    build_nlp,
    objective_value,
    pack_parameters,
    rule_values,
)
from caldoe.optim.design.settings import DesignSettings
from caldoe.optim.design.status import Status
from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments import Instrument
from caldoe.optim.propagation.observations import FloatArray, stack
from caldoe.optim.studies.base import Study
from caldoe.optim.units import OBJECTIVE_UNIT, to_internal

_ACTIVE_TOL = 1e-6
_FEAS_TOL = 1e-6


@dataclass(frozen=True)
class Objective:
    """What "smallest errors" means: measure, form and weights per estimate."""

    measure: str = "worst_case"
    form: str = "sum_of_squares"
    weights: Mapping[str, float] | None = None


@dataclass(frozen=True)
class StartOutcome:
    index: int
    start: dict[str, float]
    status: str
    solver_status: str
    objective_value: float | None
    setup: dict[str, float] | None
    iterations: int
    time_ms: float


@dataclass(frozen=True)
class ActiveConstraint:
    """A bound or constraint that holds with equality at the optimum.

    ``multiplier`` is the derivative of the optimal objective value with respect to the
    limit (objective units per unit of the limit): positive means raising the limit makes
    the optimum worse.
    """

    name: str
    kind: str
    field: str
    text: str
    value: float
    limit: float
    unit: str
    multiplier: float


@dataclass(frozen=True)
class ViolatedConstraint:
    name: str
    field: str
    text: str
    violation: float
    unit: str


@dataclass(frozen=True)
class DesignResult:
    status: str
    setup: dict[str, float]
    analysis: Analysis | None
    initial: Analysis
    objective_value: float | None
    initial_objective_value: float
    objective_units: dict[str, str]
    measure: str
    form: str
    weights: dict[str, float]
    free: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    starts: tuple[StartOutcome, ...]
    successful_starts: int
    iterations: int
    time_ms: float
    active_constraints: tuple[ActiveConstraint, ...]
    violated_constraints: tuple[ViolatedConstraint, ...]
    message: str
    hessian: str = "exact"
    method: str = "ipopt"
    starts_planned: int = 0
    stop_reason: str = ""
    extra: dict[str, float] = field(default_factory=dict)


def resolve_bounds(
    study: Study, bounds: Mapping[str, Sequence[float]] | None
) -> dict[str, tuple[float, float]]:
    """Default (thesis lab) bounds overridden by the request's, checked."""
    out = {v.name: (float(v.bounds[0]), float(v.bounds[1])) for v in study.setup}
    for name, pair in (bounds or {}).items():
        if name not in out:
            raise InvalidInput(
                f"bounds.{name}",
                f"unknown setup variable; {study.name} takes {list(study.setup_names)}",
            )
        if len(pair) != 2:
            raise InvalidInput(f"bounds.{name}", "must be a pair [low, high]")
        lo, hi = float(pair[0]), float(pair[1])
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InvalidInput(f"bounds.{name}", "must be finite numbers")
        if lo > hi:
            raise InvalidInput(f"bounds.{name}", f"the low end {lo} exceeds the high end {hi}")
        out[name] = (lo, hi)
    return out


def resolve_weights(study: Study, weights: Mapping[str, float] | None) -> dict[str, float]:
    out = {q.name: q.weight for q in study.estimates}
    for name, w in (weights or {}).items():
        if name not in out:
            raise InvalidInput(
                f"objective.weights.{name}",
                f"unknown estimate; {study.name} estimates {list(study.estimate_names)}",
            )
        if not math.isfinite(w) or w < 0:
            raise InvalidInput(f"objective.weights.{name}", "must be a finite number >= 0")
        out[name] = float(w)
    if not any(v > 0 for v in out.values()):
        raise InvalidInput("objective.weights", "at least one weight must be positive")
    return out


def _free(
    study: Study, free: Sequence[str] | None, options: Mapping[str, Any] | None = None
) -> tuple[str, ...]:
    """The set-up variables to optimize: by default every designable one this structure
    uses (not, e.g., the orientation of the axis being measured)."""
    if free is None:
        used = study.used_setup(study.options_from(dict(options or {})))
        return tuple(v.name for v in study.setup if v.designable and v.name in used)
    for name in free:
        if name not in study.setup_names:
            raise InvalidInput(
                "free",
                f"unknown setup variable {name!r}; {study.name} takes {list(study.setup_names)}",
            )
    if not free:
        raise InvalidInput("free", "name at least one setup variable to optimize")
    return tuple(n for n in study.setup_names if n in set(free))


def optimize(
    study: Study,
    *,
    setup: Mapping[str, float] | None = None,
    instrument: Instrument | None = None,
    inputs: InputSource | None = None,
    estimator: str = "closed_form",
    coverage: float = 0.95,
    lab: Mapping[str, float] | None = None,
    free: Sequence[str] | None = None,
    bounds: Mapping[str, Sequence[float]] | None = None,
    objective: Objective | None = None,
    settings: DesignSettings | None = None,
    monte_carlo: tuple[int, int] | None = None,
    options: Mapping[str, Any] | None = None,
) -> DesignResult:
    """Search the set-up that minimises the weighted estimation errors of ``study``."""
    t_begin = time.perf_counter()
    instrument = instrument or Instrument()
    objective = objective or Objective()
    settings = settings or DesignSettings()
    full_setup = resolve_setup(study, setup)
    full_lab = resolve_lab(study, lab)
    box = resolve_bounds(study, bounds)
    free_names = _free(study, free, options)
    weights = resolve_weights(study, objective.weights)
    common = dict(
        instrument=instrument,
        inputs=inputs,
        estimator=estimator,
        coverage=coverage,
        lab=full_lab,
        options=options,
    )
    initial = analyze(study, setup=full_setup, **common)  # validates the domain

    wvec = np.array([weights[q.name] for q in study.estimates])
    nlp, p, f_init, obj_scale = design_problem(
        study,
        initial,
        instrument=instrument,
        inputs=inputs,
        estimator=estimator,
        measure=objective.measure,
        form=objective.form,
        lab=full_lab,
        weights=wvec,
        options=options,
    )
    s_init = setup_vector(study, full_setup)

    units = np.array([to_internal(v.unit) for v in study.setup])
    to_z = units / nlp.scale
    lbz = np.array([box[n][0] for n in study.setup_names]) * to_z
    ubz = np.array([box[n][1] for n in study.setup_names]) * to_z
    z_init = s_init / nlp.scale
    fixed = np.array([n not in free_names for n in study.setup_names])
    lbz[fixed] = ubz[fixed] = z_init[fixed]

    starts = _starts(nlp, p, z_init, lbz, ubz, settings)
    box_z = (lbz, ubz)
    method = method_choice(nlp, settings)
    if method == "sqp" and not sqp_serves(nlp):
        raise InvalidInput(
            "solver.method",
            f"'sqp' serves design NLPs of at most {SQP_MAX_VARIABLES} variables; this one "
            f"has {nlp.x.numel()}: use 'ipopt' or 'auto'",
        )
    if method is None:
        # a small structure's first request: both methods run the multistart, and the
        # better serves the structure from then on (this request gets its answer too)
        # (progress is reported for the first of the two)
        by_ipopt = _multistart(study, nlp, "ipopt", settings, starts, p, box_z, t_begin)
        quiet = replace(settings, on_start=None)
        by_sqp = _multistart(study, _rows(nlp), "sqp", quiet, starts, p, box_z, t_begin)
        run = _better(by_ipopt, by_sqp, settings)
        if _comparable(by_ipopt, by_sqp):
            record_method(nlp, run.method)
    else:
        run_nlp = _rows(nlp) if method == "sqp" else nlp
        run = _multistart(study, run_nlp, method, settings, starts, p, box_z, t_begin)
    nlp, outcomes, solutions, stop_reason = run.nlp, run.outcomes, run.solutions, run.stop_reason

    solved = [x for x in solutions if x[0].solved and math.isfinite(x[1])]
    elapsed = 1000.0 * (time.perf_counter() - t_begin)
    shared = dict(
        initial=initial,
        initial_objective_value=f_init,
        # exactly the estimates that enter the objective: those of positive weight
        objective_units={
            q.name: OBJECTIVE_UNIT.get(q.unit, q.unit) for q in study.estimates if weights[q.name]
        },
        measure=objective.measure,
        form=objective.form,
        weights=weights,
        free=free_names,
        bounds=box,
        starts=tuple(outcomes),
        successful_starts=len(solved),
        iterations=run.iterations,
        time_ms=elapsed,
        hessian=run.hessian,
        method=run.method,
        starts_planned=len(starts),
        stop_reason=stop_reason,
    )
    if not solved:
        status = _failure_status([x[0] for x in solutions], len(starts))
        violated: tuple[ViolatedConstraint, ...] = ()
        if status is Status.INFEASIBLE and solutions:
            least = min(solutions, key=lambda x: _violation(nlp, x[2]))
            violated = _violated(nlp, least[2])
        msg = {
            Status.INFEASIBLE: "no set-up satisfies every lab constraint and bound: relax "
            "the constraints listed in violated_constraints",
            Status.TIME_LIMIT: "the time limit was reached before any start converged",
        }.get(status, "no start converged; try more starts or other bounds")
        return DesignResult(
            status=status.value,
            setup=dict(initial.setup),
            analysis=None,
            objective_value=None,
            active_constraints=(),
            violated_constraints=violated,
            message=msg,
            **shared,
        )
    best_status, best_value, best, _ = min(solved, key=lambda x: x[1])
    s_best = best.x[: nlp.n_z] * nlp.scale
    best_setup = {k: v for k, v in _api(study, s_best).items() if k in initial.setup}
    analysis = analyze(study, setup=best_setup, monte_carlo=monte_carlo, **common)
    status = Status.OPTIMAL if any(x[0] is Status.OPTIMAL for x in solved) else best_status
    active = _active(study, nlp, best, p, lbz, ubz, fixed, obj_scale, to_z)
    return DesignResult(
        status=status.value,
        setup=best_setup,
        analysis=analysis,
        objective_value=best_value,
        active_constraints=active,
        violated_constraints=(),
        message=f"best of {len(solved)} converged starts; {len(outcomes)} of {len(starts)} "
        f"run ({stop_reason})",
        **shared,
    )


@dataclass(frozen=True)
class _Run:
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


def _rows(nlp: DesignNLP) -> DesignNLP:
    """The same design NLP with its epigraph in rows, for the SQP."""
    return build_nlp(replace(nlp.structure, epigraph="rows"))


def _better(a: _Run, b: _Run, settings: DesignSettings) -> _Run:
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


def _comparable(a: _Run, b: _Run) -> bool:
    """Whether two runs say which method serves a structure: both ran to their own end
    (not the time limit) and one converged (an infeasible lab says nothing of it)."""
    cut = "the time limit was reached"
    return a.stop_reason != cut and b.stop_reason != cut and (a.best, b.best) != (None, None)


def _multistart(
    study: Study,
    nlp: DesignNLP,
    method: str,
    settings: DesignSettings,
    starts: list[FloatArray],
    p: FloatArray,
    box_z: tuple[FloatArray, FloatArray],
    t_begin: float,
) -> _Run:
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
        start_api = _api(study, z0 * nlp.scale)
        if time.perf_counter() - t_begin > settings.time_limit_s or (outcomes and budget.expired()):
            outcomes.append(
                StartOutcome(
                    i, start_api, Status.TIME_LIMIT.value, "not started", None, None, 0, 0.0
                )
            )
            stop_reason = "the time limit was reached"
            continue
        x0 = _x0(nlp, z0, p)
        if hessian is None and i == measure_at:
            # a new structure: measure both Hessians on a space-filling start (the user's
            # set-up, start 0, is often far off and slow for either)
            sol, hessian = _measure_hessians(nlp, settings, x0, p, bounds_)
            solver = get_solver(nlp, settings, hessian)
        else:
            sol = solver.solve(x0, p, *bounds_)
        iterations += sol.iterations
        z = sol.x[: nlp.n_z]
        s = z * nlp.scale
        status = sol.status
        feasible = _feasible(nlp, s, p, z, lbz, ubz)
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
                _api(study, s) if np.all(np.isfinite(s)) else None,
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
    return _Run(
        method,
        hessian or "exact",
        nlp,
        outcomes,
        solutions,
        iterations,
        stop_reason,
    )


def _measure_hessians(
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


def design_problem(
    study: Study,
    initial: Analysis,
    *,
    instrument: Instrument,
    inputs: InputSource | None,
    estimator: str,
    measure: str,
    form: str,
    lab: Mapping[str, float],
    weights: FloatArray,
    options: Mapping[str, Any] | None = None,
) -> tuple[DesignNLP, FloatArray, float, float]:
    """The NLP of this study structure and its parameters, scaled at the initial set-up.

    Returns ``(nlp, p, f_init, obj_scale)``: the objective at the initial set-up and the
    factor that makes it one (errors in units of their initial values, likewise).
    """
    n_src = inputs.n_primitives if inputs is not None else 0
    built = structure(study, instrument, options)
    active = tuple(bool(x > 0) for x in weights)
    nlp = build_nlp(Structure(built, estimator, measure, form, n_src, active))
    allobs = stack(initial.source.blocks)
    params = dict(
        b0=inputs.values if inputs is not None else np.zeros(0),
        jsrc=inputs.jacobian if inputs is not None else np.zeros((0, 0)),
        delta=allobs.half_widths,
        cov=allobs.covariance,
        weights=weights,
        lab=lab_vector(study, lab),
        wc_inputs=inputs.worst_case if inputs is not None else np.zeros(0),
    )
    s_init = setup_vector(study, initial.setup)
    unscaled = pack_parameters(nlp, **params)
    f_init = objective_value(nlp, s_init, unscaled)
    obj_scale = 1.0 / f_init if f_init > 0 and math.isfinite(f_init) else 1.0
    e0 = np.asarray(nlp.errors(s_init, unscaled).full()).ravel()
    err_scale = np.maximum(e0, 1e-12 * max(float(e0.max()), 1e-300))
    zeta_scale = float(np.max(weights * e0)) or 1.0
    p = pack_parameters(
        nlp, **params, obj_scale=obj_scale, err_scale=err_scale, zeta_scale=zeta_scale
    )
    return nlp, p, f_init, obj_scale


def _api(study: Study, s: FloatArray) -> dict[str, float]:
    return {v.name: float(s[i] / to_internal(v.unit)) for i, v in enumerate(study.setup)}


def _n_domain(nlp: DesignNLP) -> int:
    return sum(1 for k in nlp.g_kinds if k == "domain")


def _starts(
    nlp: DesignNLP,
    p: FloatArray,
    z_init: FloatArray,
    lbz: FloatArray,
    ubz: FloatArray,
    settings: DesignSettings,
) -> list[FloatArray]:
    """The user's set-up (clipped to the box) first, then domain-feasible Sobol points."""
    n_dom = _n_domain(nlp)
    starts = [np.clip(z_init, lbz, ubz)]
    need = settings.starts - 1
    if need <= 0:
        return starts
    cand = sobol_points(lbz, ubz, 8 * need + 8, settings.seed)
    with np.errstate(all="ignore"):
        ok = np.all(rule_values(nlp, cand * nlp.scale, p)[:, :n_dom] >= 0, axis=1)
    starts += list(cand[ok][:need])
    return starts


def _x0(nlp: DesignNLP, z0: FloatArray, p: FloatArray) -> FloatArray:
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


def _feasible(
    nlp: DesignNLP, s: FloatArray, p: FloatArray, z: FloatArray, lbz: FloatArray, ubz: FloatArray
) -> bool:
    if not np.all(np.isfinite(s)):
        return False
    rules = rule_values(nlp, s[None, :], p)[0]
    inside = np.all(z >= lbz - _FEAS_TOL) and np.all(z <= ubz + _FEAS_TOL)
    return bool(inside and np.all(rules >= -_FEAS_TOL))


def _failure_status(statuses: list[Status], n_starts: int) -> Status:
    if not statuses:
        return Status.TIME_LIMIT
    if all(s is Status.INFEASIBLE for s in statuses):
        return Status.INFEASIBLE
    if any(s is Status.TIME_LIMIT for s in statuses) or len(statuses) < n_starts:
        return Status.TIME_LIMIT
    if Status.INFEASIBLE in statuses:
        return Status.INFEASIBLE
    return Status.NOT_CONVERGED


def _constraint_rows(nlp: DesignNLP) -> list[int]:
    return [i for i, k in enumerate(nlp.g_kinds) if k in ("domain", "lab")]


def _violation(nlp: DesignNLP, sol) -> float:  # type: ignore[no-untyped-def]
    rows = _constraint_rows(nlp)
    g = sol.g[rows]
    return (
        float(np.sum(np.clip(nlp.g_lower[rows] - g, 0, None)))
        if np.all(np.isfinite(g))
        else math.inf
    )


def _violated(nlp: DesignNLP, sol) -> tuple[ViolatedConstraint, ...]:  # type: ignore[no-untyped-def]
    out = []
    for i in _constraint_rows(nlp):
        v = nlp.g_lower[i] - sol.g[i]
        if np.isfinite(v) and v > _FEAS_TOL:
            out.append(
                ViolatedConstraint(
                    nlp.g_names[i], nlp.g_fields[i], nlp.g_texts[i], float(v * 1e3), "mm"
                )
            )
    return tuple(out)


def _active(
    study: Study,
    nlp: DesignNLP,
    sol,
    p: FloatArray,
    lbz: FloatArray,  # type: ignore[no-untyped-def]
    ubz: FloatArray,
    fixed: FloatArray,
    obj_scale: float,
    to_z: FloatArray,
) -> tuple[ActiveConstraint, ...]:
    out = []
    z = sol.x[: nlp.n_z]
    for i, v in enumerate(study.setup):
        if fixed[i]:
            continue
        for kind, bound in (("lower_bound", lbz[i]), ("upper_bound", ubz[i])):
            if abs(z[i] - bound) <= _ACTIVE_TOL * max(1.0, abs(bound)):
                mult = -sol.lam_x[i] * to_z[i] / obj_scale
                out.append(
                    ActiveConstraint(
                        f"{v.name}_{kind}",
                        kind,
                        f"bounds.{v.name}",
                        f"{v.name} {'>=' if kind == 'lower_bound' else '<='} its bound",
                        float(z[i] / to_z[i]),
                        float(bound / to_z[i]),
                        v.unit,
                        float(mult),
                    )
                )
    lab_jac = np.asarray(nlp.lab_jacobian(sol.x, p).full(), dtype=float)
    lab_names = [lp.name for lp in study.lab_parameters]
    lab_units = [lp.unit for lp in study.lab_parameters]
    lab_vals = p[nlp.param_layout["lab"]]
    for i in _constraint_rows(nlp):
        slack = sol.g[i] - nlp.g_lower[i]
        if abs(slack) > 1e-7:
            continue
        j = int(np.argmax(np.abs(lab_jac[i]))) if lab_jac.shape[1] else -1
        if nlp.g_kinds[i] == "lab" and j >= 0 and lab_jac[i, j] != 0:
            mult = sol.lam_g[i] * lab_jac[i, j] / obj_scale
            f = to_internal(lab_units[j]) if lab_units[j] == "deg" else 1.0
            out.append(
                ActiveConstraint(
                    nlp.g_names[i],
                    "lab",
                    f"lab.{lab_names[j]}",
                    nlp.g_texts[i],
                    float(lab_vals[j] / f),
                    float(lab_vals[j] / f),
                    lab_units[j],
                    float(mult * f),
                )
            )
        else:
            out.append(
                ActiveConstraint(
                    nlp.g_names[i],
                    nlp.g_kinds[i],
                    nlp.g_fields[i],
                    nlp.g_texts[i],
                    float(sol.g[i] * 1e3),
                    float(nlp.g_lower[i] * 1e3),
                    "mm",
                    float(-sol.lam_g[i] * 1e-3 / obj_scale),
                )
            )
    return tuple(out)
