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
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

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
from caldoe.optim.design.constraints import (
    active_constraints,
    violated_constraints,
    violation,
)
from caldoe.optim.design.ipopt import (
    SQP_MAX_VARIABLES,
    method_choice,
    record_method,
    sqp_serves,
)
from caldoe.optim.design.problem import (
    DesignNLP,
    Structure,
    build_nlp,
    objective_value,
    pack_parameters,
)
from caldoe.optim.design.results import (
    DesignResult,
    Objective,
    ViolatedConstraint,
)
from caldoe.optim.design.settings import DesignSettings
from caldoe.optim.design.starts import (
    Run,
    api_setup,
    better_run,
    comparable_runs,
    failure_status,
    gauss_newton_rows,
    multistart,
    start_points,
)
from caldoe.optim.design.status import Status
from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments import Instrument
from caldoe.optim.propagation.observations import FloatArray, stack
from caldoe.optim.studies.base import Study
from caldoe.optim.units import OBJECTIVE_UNIT, to_internal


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
    """Search the set-up that minimises the weighted estimation errors of ``study``.

    The stages: resolve the request and analyze its initial set-up; build the scaled NLP
    of the study structure (:func:`design_problem`) and its box in scaled variables
    (:func:`scaled_box`); run the multistart (:func:`run_multistart`); answer with the best
    converged start and its analysis, or with the status of the failure.
    """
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

    nlp, p, f_init, obj_scale = design_problem(
        study,
        initial,
        instrument=instrument,
        inputs=inputs,
        estimator=estimator,
        measure=objective.measure,
        form=objective.form,
        lab=full_lab,
        weights=np.array([weights[q.name] for q in study.estimates]),
        options=options,
    )
    z_box = scaled_box(study, nlp, box, setup_vector(study, full_setup), free_names)
    starts = start_points(nlp, p, z_box.initial, z_box.lower, z_box.upper, settings)
    run = run_multistart(study, nlp, settings, starts, p, (z_box.lower, z_box.upper), t_begin)

    solved = [x for x in run.solutions if x[0].solved and math.isfinite(x[1])]
    shared = _run_summary(study, initial, f_init, objective, weights, run, len(solved))
    shared.update(free=free_names, bounds=box, starts_planned=len(starts))
    shared["time_ms"] = 1000.0 * (time.perf_counter() - t_begin)
    if not solved:
        return _failure(run.nlp, run.solutions, len(starts), initial, shared)
    best_status, best_value, best, _ = min(solved, key=lambda x: x[1])
    s_best = best.x[: run.nlp.n_z] * run.nlp.scale
    best_setup = {k: v for k, v in api_setup(study, s_best).items() if k in initial.setup}
    analysis = analyze(study, setup=best_setup, monte_carlo=monte_carlo, **common)
    status = Status.OPTIMAL if any(x[0] is Status.OPTIMAL for x in solved) else best_status
    active = active_constraints(
        study, run.nlp, best, p, z_box.lower, z_box.upper, z_box.fixed, obj_scale, z_box.to_z
    )
    return DesignResult(
        status=status.value,
        setup=best_setup,
        analysis=analysis,
        objective_value=best_value,
        active_constraints=active,
        violated_constraints=(),
        message=f"best of {len(solved)} converged starts; {len(run.outcomes)} of "
        f"{len(starts)} run ({run.stop_reason})",
        **shared,
    )


def _run_summary(
    study: Study,
    initial: Analysis,
    f_init: float,
    objective: Objective,
    weights: Mapping[str, float],
    run: Run,
    successful: int,
) -> dict[str, Any]:
    """What every design answer reports of its request and its multistart."""
    return dict(
        initial=initial,
        initial_objective_value=f_init,
        # exactly the estimates that enter the objective: those of positive weight
        objective_units={
            q.name: OBJECTIVE_UNIT.get(q.unit, q.unit) for q in study.estimates if weights[q.name]
        },
        measure=objective.measure,
        form=objective.form,
        weights=weights,
        starts=tuple(run.outcomes),
        successful_starts=successful,
        iterations=run.iterations,
        hessian=run.hessian,
        method=run.method,
        stop_reason=run.stop_reason,
    )


@dataclass(frozen=True)
class ScaledBox:
    """The set-up's box in the NLP's scaled variables ``z = s / scale``; a variable left
    out of ``free`` is held at its initial value (``lower = upper``)."""

    lower: FloatArray
    upper: FloatArray
    initial: FloatArray
    fixed: FloatArray  # bool, per set-up variable
    to_z: FloatArray  # API unit -> scaled variable, per set-up variable


def scaled_box(
    study: Study,
    nlp: DesignNLP,
    box: Mapping[str, tuple[float, float]],
    s_init: FloatArray,
    free_names: tuple[str, ...],
) -> ScaledBox:
    """The bounds ``box`` (API units) and the initial set-up ``s_init`` (internal units)
    in scaled variables."""
    units = np.array([to_internal(v.unit) for v in study.setup])
    to_z = units / nlp.scale
    lbz = np.array([box[n][0] for n in study.setup_names]) * to_z
    ubz = np.array([box[n][1] for n in study.setup_names]) * to_z
    z_init = s_init / nlp.scale
    fixed = np.array([n not in free_names for n in study.setup_names])
    lbz[fixed] = ubz[fixed] = z_init[fixed]
    return ScaledBox(lbz, ubz, z_init, fixed, to_z)


def run_multistart(
    study: Study,
    nlp: DesignNLP,
    settings: DesignSettings,
    starts: list[FloatArray],
    p: FloatArray,
    box_z: tuple[FloatArray, FloatArray],
    t_begin: float,
) -> Run:
    """The multistart by the method the settings and the structure's record choose.

    A small structure's first request runs both Ipopt and the Gauss-Newton SQP over the
    same starts; the better serves the structure from then on, and this request gets its
    answer too (progress is reported for the first of the two)."""
    method = method_choice(nlp, settings)
    if method == "sqp" and not sqp_serves(nlp):
        raise InvalidInput(
            "solver.method",
            f"'sqp' serves design NLPs of at most {SQP_MAX_VARIABLES} variables; this one "
            f"has {nlp.x.numel()}: use 'ipopt' or 'auto'",
        )
    if method is not None:
        run_nlp = gauss_newton_rows(nlp) if method == "sqp" else nlp
        return multistart(study, run_nlp, method, settings, starts, p, box_z, t_begin)
    by_ipopt = multistart(study, nlp, "ipopt", settings, starts, p, box_z, t_begin)
    quiet = replace(settings, on_start=None)
    by_sqp = multistart(study, gauss_newton_rows(nlp), "sqp", quiet, starts, p, box_z, t_begin)
    run = better_run(by_ipopt, by_sqp, settings)
    if comparable_runs(by_ipopt, by_sqp):
        record_method(nlp, run.method)
    return run


def _failure(
    nlp: DesignNLP,
    solutions: Sequence[Any],
    planned: int,
    initial: Analysis,
    shared: Mapping[str, Any],
) -> DesignResult:
    """The answer when no start converged: its status, and for an infeasible lab the
    constraints the least violating start breaks."""
    status = failure_status([x[0] for x in solutions], planned)
    violated: tuple[ViolatedConstraint, ...] = ()
    if status is Status.INFEASIBLE and solutions:
        least = min(solutions, key=lambda x: violation(nlp, x[2]))
        violated = violated_constraints(nlp, least[2])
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
