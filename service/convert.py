"""Translate between the wire contract (schemas) and the core (optim dataclasses)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from caldoe.optim.analysis import Analysis, Region
from caldoe.optim.chain import InputSource, given
from caldoe.optim.design import DesignResult, DesignSettings, Objective
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import Study
from caldoe.optim.sweep import SweepResult
from caldoe.schemas import common as wire
from caldoe.schemas import responses as out
from caldoe.schemas import sweep as sweep_out


def instrument(spec: wire.Instrument) -> Instrument:
    return Instrument(
        azimuth_arcsec=spec.azimuth_resolution_arcsec,
        elevation_arcsec=spec.elevation_resolution_arcsec,
        length_mm=dict(spec.length_accuracy_mm)
        if isinstance(spec.length_accuracy_mm, dict)
        else spec.length_accuracy_mm,
        distribution=spec.distribution,
        encoder_arcsec=spec.encoder_resolution_arcsec,
        load_N=spec.load_accuracy_N,
        lever_mm=spec.lever_accuracy_mm,
        dial_gauge_mm=spec.dial_gauge_resolution_mm,
        degrees_of_freedom=dict(spec.degrees_of_freedom),
    )


def given_values(model: Any) -> dict[str, float]:
    """The fields of a set-up or lab model that the request actually gives."""
    return {k: v for k, v in model.model_dump().items() if v is not None}


def baseline(study: Study, spec: wire.Baseline) -> InputSource:
    names = [q.name for q in study.inputs]
    units = [q.unit for q in study.inputs]
    values = [getattr(spec, n) for n in names]
    return given(names, units, values, spec.covariance, spec.worst_case, field="baseline")


def objective(spec: wire.Objective) -> Objective:
    return Objective(measure=spec.measure, form=spec.form, weights=spec.weights)


def settings(
    spec: wire.SolverOptions,
    time_limit_s: float | None = None,
    *,
    compiled: bool = False,
    compile_wait: bool = False,
    on_start: Callable[[int, int, float | None, float], None] | None = None,
) -> DesignSettings:
    """Solver settings; a server's time limit caps the request's own and Ipopt's per start."""
    limits = (
        {}
        if time_limit_s is None
        else {
            "time_limit_s": min(spec.time_limit_s, time_limit_s),
            "start_time_limit_s": time_limit_s,
        }
    )
    return DesignSettings(
        **{
            "starts": spec.starts,
            "seed": spec.seed,
            "max_iter": spec.max_iter,
            "time_limit_s": spec.time_limit_s,
            "agree": spec.agree,
            "hessian": spec.hessian,
            "method": spec.method,
            "compiled": compiled,
            "compile_wait": compile_wait,
            "on_start": on_start,
            **limits,
        }
    )


def _region(r: Region | None) -> out.Ellipsoid | None:
    if r is None:
        return None
    return out.Ellipsoid.model_construct(
        names=list(r.names),
        unit=r.unit,
        coverage=r.coverage,
        radii=list(r.radii),
        axes=[list(a) for a in r.axes],
        quantile=r.quantile,
        kappa=r.kappa,
        method=r.method,
    )


def _fields(obj: Any) -> dict[str, Any]:
    """A flat dataclass's fields (``dataclasses.asdict`` deep-copies: ten times slower)."""
    return dict(vars(obj))


def _monte_carlo(mc: Any) -> out.MonteCarlo:
    fields = _fields(mc)
    fields["histogram"] = {
        name: out.Histogram.model_construct(edges=list(edges), counts=list(counts))
        for name, (edges, counts) in mc.histogram.items()
    }
    return out.MonteCarlo.model_construct(**fields)


def analysis_fields(a: Analysis) -> dict[str, Any]:
    """The fields of an :class:`~schemas.responses.AnalyzeResponse` for an analysis.

    The core's results are already checked, so the models are constructed unvalidated.
    """
    estimates = {}
    for e in a.estimates:
        d = _fields(e)
        name = d.pop("name")
        d["contributions"] = [
            out.Contribution.model_construct(**_fields(c)) for c in e.contributions
        ]
        estimates[name] = out.Estimate.model_construct(**d)
    mc = a.monte_carlo
    return dict(
        study=a.study,
        estimator=a.estimator,
        setup=a.setup,
        lab=a.lab,
        estimates=estimates,
        covariance=out.Covariance.model_construct(
            names=list(a.covariance_names),
            matrix=[list(r) for r in a.covariance],
            correlation=[list(r) for r in a.correlation],
        ),
        observations=[out.Observation.model_construct(**_fields(o)) for o in a.observations],
        ellipsoid=_region(a.ellipsoid),
        zonotope_ellipsoid=_region(a.zonotope_ellipsoid),
        monte_carlo=_monte_carlo(mc) if mc else None,
        inputs_origin=a.inputs_origin,
        warnings=list(a.warnings),
    )


def analysis_response(
    a: Analysis, precal: out.AnalyzeResponse | None = None
) -> out.AnalyzeResponse:
    return out.AnalyzeResponse(**analysis_fields(a), precalibration=precal)


def design_response(
    r: DesignResult, precal: out.AnalyzeResponse | None = None
) -> out.OptimizeResponse:
    initial = analysis_response(r.initial, precal)
    best = analysis_fields(r.analysis) if r.analysis is not None else analysis_fields(r.initial)
    if r.analysis is None:  # no design: report the initial set-up's analysis, status says why
        best["warnings"] = [*best["warnings"], r.message]
    return out.OptimizeResponse(
        **best,
        precalibration=precal,
        status=r.status,
        initial=initial,
        solver=out.SolverReport(
            status=r.status,
            starts=[out.StartReport(**asdict(s)) for s in r.starts],
            successful_starts=r.successful_starts,
            starts_planned=r.starts_planned,
            stop_reason=r.stop_reason,
            method=r.method,
            hessian=r.hessian,
            iterations=r.iterations,
            time_ms=r.time_ms,
            message=r.message,
        ),
        objective_value=r.objective_value,
        initial_objective_value=r.initial_objective_value,
        objective_units=r.objective_units,
        objective_weights={k: r.weights[k] for k in r.objective_units},
        objective_measure=r.measure,
        objective_form=r.form,
        free=list(r.free),
        bounds=r.bounds,
        active_constraints=[out.ActiveConstraint(**asdict(c)) for c in r.active_constraints],
        violated_constraints=[out.ViolatedConstraint(**asdict(c)) for c in r.violated_constraints],
    )


def sweep_response(r: SweepResult) -> sweep_out.SweepResponse:
    """The wire answer of a sweep.  Its points are built unvalidated (``model_construct``:
    the core's own floats and statuses), since validating a 100 x 100 grid of 23 estimates
    took 2 s of a request's time limit; the response as a whole keeps its schema."""
    estimate, point = (
        sweep_out.SweepEstimate.model_construct,
        sweep_out.SweepPointOut.model_construct,
    )
    points = [
        point(
            values=p.values,
            status=p.status,
            rules=list(p.rules),
            estimates=None
            if p.estimates is None
            else {
                k: estimate(
                    value=v.value,
                    worst_case=v.worst_case,
                    standard_uncertainty=v.standard_uncertainty,
                    thesis_intermediate=v.thesis_intermediate,
                )
                for k, v in p.estimates.items()
            },
            setup=p.setup,
            objective_value=p.objective_value,
        )
        for p in r.points
    ]
    return sweep_out.SweepResponse.model_construct(
        study=r.study,
        estimator=r.estimator,
        axes=[
            sweep_out.SweepAxisOut(
                name=a.name, values=list(a.values), tied=list(a.tied), tied_ratio=list(a.ratios)
            )
            for a in r.axes
        ],
        units=r.units,
        optimize_rest=r.optimize_rest,
        points=points,
        time_ms=r.time_ms,
        complete=r.complete,
        message=r.message,
    )
