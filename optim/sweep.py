"""Sweeps: how each estimate's error moves with one set-up variable, or two on a grid.

The rest of the request stays fixed.  Every point is one row of a batched CasADi
evaluation (``BuiltStudy.at_setup_closed`` or ``at_setup_ls`` mapped over the points), so a
200-point sweep costs about one analysis, not 200; the worst case ``|J| Delta`` (thesis eq.
5.2.2) and the standard uncertainty ``sqrt(diag(J Sigma J^T))`` then follow per point as
in :func:`optim.analysis.analyze`.  Points outside the model's domain (where the
estimator is undefined) carry no errors and name the rule they break; points that break a
lab rule are computed and name it.

With ``optimize_rest`` the other free variables are re-optimized at each point, started
from the neighbour's optimum (the points in sweep order), which is what a layout curve
("the best error reachable for each baseline length L") needs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from caldoe.optim.analysis import (
    lab_vector,
    own_block,
    resolve_lab,
    resolve_setup,
    setup_vector,
    structure,
)
from caldoe.optim.analysis.intermediate import defined_thesis, thesis_worst_cases
from caldoe.optim.analysis.linearize import least_squares_weight
from caldoe.optim.chain import InputSource
from caldoe.optim.design import DesignSettings, Objective, optimize
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.propagation.observations import stack
from caldoe.optim.propagation.sensitivity import implicit_jacobians
from caldoe.optim.studies.base import Study
from caldoe.optim.units import to_internal

#: At most this many points in one sweep (a 2-D grid of 100 x 100).
MAX_POINTS = 10_000


@dataclass(frozen=True)
class Axis:
    """A swept set-up variable and its values (API units); ``tied`` variables take the
    same values (Y2 with Y1: both theodolites' distance from the ruler, as Fig. 5.2 varies
    "the Y distance")."""

    name: str
    values: tuple[float, ...]
    tied: tuple[str, ...] = ()
    ratios: tuple[float, ...] = ()
    """Each tied variable's value over the axis's (1 each by default)."""


@dataclass(frozen=True)
class PointEstimate:
    value: float
    worst_case: float
    standard_uncertainty: float
    thesis_intermediate: float | None = None
    """Appendix B's worst case (:mod:`optim.propagation.intermediate`), closed form only."""


@dataclass(frozen=True)
class SweepPoint:
    """One point: the swept values, its status and, where defined, every estimate's errors.

    ``status``: ``ok``; ``lab`` (computed, but a lab rule breaks: ``rules`` names them);
    ``domain`` (outside the model's domain: no errors, ``rules`` names the rule);
    ``singular`` (the estimator is singular there); with ``optimize_rest`` also the design's
    own status when it did not converge.
    """

    values: dict[str, float]
    status: str
    rules: tuple[str, ...]
    estimates: dict[str, PointEstimate] | None
    setup: dict[str, float]
    objective_value: float | None = None


@dataclass(frozen=True)
class SweepResult:
    study: str
    estimator: str
    axes: tuple[Axis, ...]
    points: tuple[SweepPoint, ...]  # row-major: the last axis varies fastest
    units: dict[str, str]
    optimize_rest: bool
    time_ms: float
    complete: bool
    message: str


def resolve_axes(study: Study, axes: Sequence[tuple[Any, ...]]) -> tuple[Axis, ...]:
    """The request's axes ``(name, values[, tied[, ratios]])``, checked: one or two known,
    distinct variables, finite values."""
    if not 1 <= len(axes) <= 2:
        raise InvalidInput("sweep.axes", "sweep one set-up variable, or two on a grid")
    out = []
    seen: set[str] = set()
    for i, (name, values, *rest) in enumerate(axes):
        where = f"sweep.axes.{i}"
        tied = tuple(rest[0]) if rest else ()
        ratios = tuple(float(r) for r in rest[1]) if len(rest) > 1 and rest[1] else ()
        ratios = ratios or (1.0,) * len(tied)
        if len(ratios) != len(tied) or not all(math.isfinite(r) for r in ratios):
            raise InvalidInput(f"{where}.tied_ratio", "give one finite ratio per tied variable")
        for field, n in ((f"{where}.name", name), *((f"{where}.tied", t) for t in tied)):
            if n not in study.setup_names:
                raise InvalidInput(
                    field,
                    f"unknown setup variable {n!r}; {study.name} takes {list(study.setup_names)}",
                )
            if n in seen:
                raise InvalidInput(field, f"{n} is swept twice: the axes must be distinct")
            seen.add(n)
        vals = tuple(float(v) for v in values)
        if not vals:
            raise InvalidInput(f"{where}.values", "give at least one value")
        if not all(math.isfinite(v) for v in vals):
            raise InvalidInput(f"{where}.values", "must be finite numbers")
        out.append(Axis(name, vals, tied, ratios))
    n = math.prod(len(a.values) for a in out)
    if n > MAX_POINTS:
        raise InvalidInput("sweep.axes", f"at most {MAX_POINTS} points in one sweep; got {n}")
    return tuple(out)


def _grid(axes: tuple[Axis, ...]) -> list[dict[str, float]]:
    """The points, row-major (the last axis fastest), tied variables set alike."""

    def at(axis: Axis, v: float) -> dict[str, float]:
        return {axis.name: v, **{t: r * v for t, r in zip(axis.tied, axis.ratios, strict=True)}}

    if len(axes) == 1:
        return [at(axes[0], v) for v in axes[0].values]
    return [at(axes[0], a) | at(axes[1], b) for a in axes[0].values for b in axes[1].values]


def sweep(
    study: Study,
    axes: Sequence[tuple[Any, ...]],
    *,
    setup: Mapping[str, float] | None = None,
    instrument: Instrument | None = None,
    inputs: InputSource | None = None,
    estimator: str = "closed_form",
    lab: Mapping[str, float] | None = None,
    options: Mapping[str, Any] | None = None,
    optimize_rest: bool = False,
    free: Sequence[str] | None = None,
    bounds: Mapping[str, Sequence[float]] | None = None,
    objective: Objective | None = None,
    settings: DesignSettings | None = None,
    deadline: float | None = None,
) -> SweepResult:
    """Each estimate's worst case and standard uncertainty over the swept set-ups."""
    t0 = time.perf_counter()
    instrument = instrument or Instrument()
    grid_axes = resolve_axes(study, axes)
    base = resolve_setup(study, setup)
    full_lab = resolve_lab(study, lab)
    if study.inputs and inputs is None:
        raise InvalidInput(
            "baseline",
            f"study {study.name!r} needs its inputs {[q.name for q in study.inputs]}",
        )
    rows = _grid(grid_axes)
    units = {q.name: q.unit for q in study.estimates}
    if optimize_rest:
        points, complete = _optimized(
            study,
            rows,
            base,
            instrument=instrument,
            inputs=inputs,
            estimator=estimator,
            lab=full_lab,
            options=options,
            free=free,
            bounds=bounds,
            objective=objective,
            settings=settings,
            deadline=deadline,
        )
    else:
        points, complete = _batched(
            study, rows, base, instrument, inputs, estimator, full_lab, options, deadline
        )
    done = sum(1 for p in points if p.status != "not_run")
    message = (
        f"{len(points)} points"
        if complete
        else f"stopped at the time limit after {done} of {len(points)} points"
    )
    return SweepResult(
        study=study.name,
        estimator=estimator,
        axes=grid_axes,
        points=tuple(points),
        units=units,
        optimize_rest=optimize_rest,
        time_ms=1000.0 * (time.perf_counter() - t0),
        complete=complete,
        message=message,
    )


#: Points evaluated in one mapped call of a batched sweep: the Jacobians of a chunk of a
#: large study (link_parameters: 23 estimates over about 150 readings) stay a few tens of
#: MB, and the deadline is checked between chunks.
CHUNK = 256


def _batched(  # type: ignore[no-untyped-def]
    study: Study, rows, base, instrument, inputs, estimator, full_lab, options, deadline
) -> tuple[list[SweepPoint], bool]:
    """Every point, :data:`CHUNK` at a time in mapped evaluations of the study's at-set-up
    function, until ``deadline`` (``time.monotonic()``): the points not reached by then are
    ``not_run`` and the sweep is incomplete."""
    points: list[SweepPoint] = []
    for k in range(0, len(rows), CHUNK):
        if deadline is not None and time.monotonic() > deadline:
            points += [SweepPoint(row, "not_run", (), None, {}) for row in rows[k:]]
            return points, False
        chunk = rows[k : k + CHUNK]
        points += _batched_chunk(
            study, chunk, base, instrument, inputs, estimator, full_lab, options
        )
    return points, True


def _batched_chunk(  # type: ignore[no-untyped-def]
    study: Study, rows, base, instrument, inputs, estimator, full_lab, options
) -> list[SweepPoint]:
    """The points of ``rows`` in one mapped evaluation of the study's at-set-up function."""
    if estimator not in ("closed_form", "least_squares"):
        raise InvalidInput("estimator", "must be one of ['closed_form', 'least_squares']")
    built = structure(study, instrument, options)
    used = set(study.used_setup(built.options))
    setups = [{**base, **r} for r in rows]
    s = np.array([setup_vector(study, x) for x in setups])
    n = s.shape[0]
    b0 = inputs.values if inputs is not None else np.zeros(0)
    b = np.tile(b0, (n, 1))
    with np.errstate(all="ignore"):
        if estimator == "closed_form":
            domain, m0, q0, jm_t, jb_t = evaluate_rows(built.at_setup_closed, s, b)
            jm, jb = np.swapaxes(jm_t, 1, 2), np.swapaxes(jb_t, 1, 2)
        else:
            domain, m0, u0, hu_t, hb_t = evaluate_rows(built.at_setup_ls, s, b)
            hu, hb = np.swapaxes(hu_t, 1, 2), np.swapaxes(hb_t, 1, 2)
        lab_vals = evaluate_rows(
            built.lab_function, s, b, np.tile(lab_vector(study, full_lab), (n, 1))
        )[0]
    own = own_block(built, instrument, m0[0])
    blocks = (*inputs.blocks, own) if inputs is not None else (own,)
    allobs = stack(blocks)
    k = len(study.estimates)
    jac = np.full((n, k, allobs.half_widths.size), np.nan)
    q = np.full((n, k), np.nan)
    inside = np.all(np.isfinite(domain) & (domain > 0), axis=1)
    singular = np.zeros(n, dtype=bool)
    if estimator == "closed_form":
        q[inside] = q0[inside]
        jm_in, jb_in = jm[inside], jb[inside]
    else:
        du_dm, du_db, ok = implicit_jacobians(hu[inside], hb[inside], least_squares_weight(own))
        qi, gu_t, gb_t = evaluate_rows(built.from_unknowns, u0[inside], b[inside])
        gu, gb = np.swapaxes(gu_t, 1, 2), np.swapaxes(gb_t, 1, 2)
        q[inside] = qi
        jm_in, jb_in = gu @ du_dm, gu @ du_db + gb
        singular[np.flatnonzero(inside)[~ok]] = True
    jac[inside] = np.concatenate([jb_in @ inputs.jacobian, jm_in], axis=2) if inputs else jm_in
    with np.errstate(all="ignore"):
        singular |= inside & ~np.all(np.isfinite(jac) & np.isfinite(q[:, :, None]), axis=(1, 2))
        wc = np.abs(jac) @ allobs.half_widths
        var = np.einsum("nkj,jl,nkl->nk", jac, allobs.covariance, jac)
    u = np.sqrt(np.clip(var, 0.0, None))
    fq = np.array([1.0 / to_internal(x.unit) for x in study.estimates])
    thesis = np.full((n, k), np.nan)
    if estimator == "closed_form" and inside.any():
        wc_in = inputs.worst_case if inputs is not None else np.zeros(0)
        thesis[inside] = thesis_worst_cases(built, m0[inside], b[inside], own.half_widths, wc_in)
    thesis = defined_thesis(thesis, wc)  # NaN where Appendix B's sums are singular
    q, wc, u, thesis = q * fq, wc * fq, u * fq, thesis * fq
    names = [x.name for x in study.estimates]
    lab_ok = lab_vals >= -1e-6
    points = []
    for i in range(n):
        shown = {key: v for key, v in setups[i].items() if key in used}
        if not inside[i]:
            broken = tuple(
                r.name
                for r, v in zip(built.domain_rules, domain[i], strict=True)
                if not (np.isfinite(v) and v > 0)
            )
            points.append(SweepPoint(rows[i], "domain", broken, None, shown))
            continue
        if singular[i]:
            points.append(SweepPoint(rows[i], "singular", (), None, shown))
            continue
        est = {
            name: PointEstimate(
                float(q[i, c]),
                float(wc[i, c]),
                float(u[i, c]),
                float(thesis[i, c])
                if estimator == "closed_form" and np.isfinite(thesis[i, c])
                else None,
            )
            for c, name in enumerate(names)
        }
        lab_broken = ()
        if not lab_ok[i].all():
            lab_broken = tuple(r.name for r, ok in zip(built.lab_rules, lab_ok[i]) if not ok)
        points.append(SweepPoint(rows[i], "lab" if lab_broken else "ok", lab_broken, est, shown))
    return points


def _optimized(  # type: ignore[no-untyped-def]
    study: Study,
    rows,
    base,
    *,
    instrument,
    inputs,
    estimator,
    lab,
    options,
    free,
    bounds,
    objective,
    settings,
    deadline,
) -> tuple[list[SweepPoint], bool]:
    """Re-optimize the other free variables at each point, from the neighbour's optimum."""
    swept = set(rows[0])
    names = [n for n in (free or _default_free(study, options)) if n not in swept]
    if not names:
        raise InvalidInput("free", "optimize_rest needs a free variable that is not swept")
    settings = settings or DesignSettings()
    points: list[SweepPoint] = []
    start = dict(base)
    complete = True
    for row in rows:
        if deadline is not None and time.monotonic() > deadline:
            complete = False
            points.append(SweepPoint(row, "not_run", (), None, {}))
            continue
        setup = {**start, **row}
        try:
            r = optimize(
                study,
                setup=setup,
                instrument=instrument,
                inputs=inputs,
                estimator=estimator,
                lab=lab,
                free=names,
                bounds=bounds,
                objective=objective,
                settings=settings,
                options=options,
            )
        except InvalidInput as exc:
            points.append(SweepPoint(row, "domain", (exc.field,), None, {}))
            continue
        if r.analysis is None:
            points.append(SweepPoint(row, r.status, (), None, dict(r.setup)))
            continue
        est = {
            e.name: PointEstimate(
                e.value, e.worst_case, e.standard_uncertainty, e.thesis_intermediate
            )
            for e in r.analysis.estimates
        }
        status = "ok" if r.status == "optimal" else r.status
        points.append(SweepPoint(row, status, (), est, dict(r.setup), r.objective_value))
        start = {**start, **{k: v for k, v in r.setup.items() if k in names}}  # warm start
    return points, complete


def _default_free(study: Study, options: Mapping[str, Any] | None) -> list[str]:
    used = study.used_setup(study.options_from(dict(options or {})))
    return [v.name for v in study.setup if v.designable and v.name in used]


__all__ = ["MAX_POINTS", "Axis", "PointEstimate", "SweepPoint", "SweepResult", "sweep"]
