"""Analysis of one set-up of any study: readings, sensitivities, error measures, regions.

The pipeline is the same for every study:

1. the set-up ``s`` (API units) is checked against the model's domain;
2. the exact readings ``m0 = h(s)`` are synthesized (the inverse trigonometric analysis);
3. the sensitivity ``J = dq/dm`` of the estimates to every primitive observation comes by
   AD through the closed form, or by the implicit-function theorem on the forward model
   (least squares); carried-in inputs add their own primitives (:mod:`optim.chain`);
4. the worst-case bound, covariance, standard and expanded uncertainties, the budget, the
   confidence ellipsoid and its polyhedron counterpart, and optionally a Monte Carlo check
   that runs the real estimator, are computed and returned in API units.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from caldoe.optim.analysis.intermediate import defined_thesis, thesis_worst_case
from caldoe.optim.analysis.linearize import (
    Linearization,
    batch_estimator,
    linearize,
)
from caldoe.optim.analysis.results import (
    Analysis,
    Contribution,
    EstimateResult,
    MonteCarloSummary,
    ObservationResult,
    Region,
)
from caldoe.optim.analysis.setup import (
    lab_vector,
    lab_violations,
    resolve_lab,
    resolve_setup,
    setup_vector,
    structure,
)
from caldoe.optim.chain import InputSource
from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments import Instrument
from caldoe.optim.propagation import measures, regions
from caldoe.optim.propagation import montecarlo as mc
from caldoe.optim.propagation.observations import (
    FloatArray,
    ObservationBlock,
    bound_from_resolution,
    stack,
)
from caldoe.optim.studies.base import BuiltStudy, Study
from caldoe.optim.units import to_internal


def _region(names: tuple[str, ...], unit: str, ell: regions.Ellipsoid, f: float) -> Region:
    return Region(
        names=names,
        unit=unit,
        radii=tuple(float(r * f) for r in ell.radii),
        axes=tuple(tuple(float(x) for x in row) for row in ell.axes),
        coverage=ell.probability,
        quantile=ell.quantile,
        kappa=ell.kappa,
        method=ell.method,
    )


def _check_request(study: Study, inputs: InputSource | None, coverage: float) -> None:
    if not (0.0 < coverage < 1.0):
        raise InvalidInput("coverage", "must lie strictly between 0 and 1")
    if study.inputs and inputs is None:
        raise InvalidInput(
            "baseline",
            f"study {study.name!r} needs its inputs "
            f"{[q.name for q in study.inputs]} (a baseline or a pre-calibration)",
        )


def _carried_source(study: Study, lin: Linearization, units: _Units, estimator: Any) -> InputSource:
    """The estimates as another study's inputs: values, the primitive blocks behind them,
    ``dq/dm`` and the real estimator (:mod:`optim.analysis.chaining`)."""
    return InputSource(
        names=study.estimate_names,
        units=tuple(units.estimates),
        values=lin.q0,
        blocks=lin.blocks,
        jacobian=lin.jacobian,
        estimator=estimator,
        origin=study.name,
    )


def analyze(
    study: Study,
    *,
    setup: Mapping[str, float] | None = None,
    instrument: Instrument | None = None,
    inputs: InputSource | None = None,
    estimator: str = "closed_form",
    coverage: float = 0.95,
    lab: Mapping[str, float] | None = None,
    monte_carlo: tuple[int, int] | None = None,
    chi2_quantile: float | None = None,
    kappa: float | None = None,
    deadline: float | None = None,
    options: Mapping[str, Any] | None = None,
) -> Analysis:
    """Predict the estimation errors of ``study`` at one set-up: the stages in order.

    Parameters
    ----------
    setup : mapping, optional
        Set-up variables in API units (mm, degrees); missing ones take the study default.
    instrument : Instrument, optional
        Resolutions; the thesis's 3" theodolites and 0.1 mm ruler by default.
    inputs : InputSource, optional
        Carried-in quantities (required when the study has inputs, e.g. ``point``).
    estimator : {"closed_form", "least_squares"}
    coverage : float
        Coverage probability of the expanded uncertainties and the ellipsoids.
    monte_carlo : (samples, seed), optional
        Run the Monte Carlo check with the real estimator.
    deadline : float, optional
        ``time.monotonic()`` after which the Monte Carlo check stops drawing.
    options : mapping, optional
        Structure options of the request (``Study.options_from`` reads them).
    """
    instrument = instrument or Instrument()
    # 1. the set-up and the lab
    _check_request(study, inputs, coverage)
    full_setup = resolve_setup(study, setup)
    full_lab = resolve_lab(study, lab)
    built = structure(study, instrument, options)
    s = setup_vector(study, full_setup)
    b0 = inputs.values if inputs is not None else np.zeros(0)
    # 2-3. readings, observation blocks, sensitivities
    lin = linearize(built, s, instrument, inputs, estimator)
    allobs = stack(lin.blocks)
    # 4. measures and budget, in API units
    m = _measures(lin, allobs)
    units = _Units.of(study, built, instrument, inputs)
    thesis = None
    if estimator == "closed_form":  # 5. the thesis's Appendix B measure
        wc_in = inputs.worst_case if inputs is not None else np.zeros(0)
        thesis = defined_thesis(
            thesis_worst_case(built, lin.own.values, b0, lin.own.half_widths, wc_in), m.wc
        )
    estimates = _estimates(study, lin, allobs, m, units, coverage, thesis)
    observations = _observations(allobs, instrument, units)
    # 6. regions and the Monte Carlo check
    ellipsoid, zonotope, region_idx = _regions(
        study, lin, allobs, m.cov_q, units, coverage, chi2_quantile, kappa
    )
    summary = None
    if monte_carlo is not None:
        est = batch_estimator(built, s, instrument, inputs, estimator, lin.own)
        summary = _monte_carlo(
            study, est, lin, m.cov_q, units, monte_carlo, coverage, region_idx, deadline, estimator
        )
    # 7. the answer
    warnings = tuple(
        f"the set-up breaks the lab constraint {v}"
        for v in lab_violations(built, s, b0, lab_vector(study, full_lab))
    ) + tuple(
        f"{q.name}: Appendix B's measure (thesis_intermediate) is undefined here: its sums "
        f"divide by an intermediate at or near zero (B.3.3: a sighted point at X = 0 in "
        f"R_f), so it is null; the exact worst case is not affected"
        for q, t in zip(study.estimates, thesis if thesis is not None else (), strict=False)
        if not math.isfinite(t)
    )
    estimator_fn = batch_estimator(built, s, instrument, inputs, estimator, lin.own)
    used = set(study.used_setup(built.options))
    return Analysis(
        study=study.name,
        estimator=estimator,
        setup={k: v for k, v in full_setup.items() if k in used},  # what the model reads
        lab=full_lab,
        estimates=estimates,
        covariance_names=study.estimate_names,
        covariance=_rows(m.cov_q * np.outer(units.fq, units.fq)),
        correlation=_rows(measures.correlation(m.cov_q)),
        observations=observations,
        ellipsoid=ellipsoid,
        zonotope_ellipsoid=zonotope,
        monte_carlo=summary,
        warnings=warnings,
        inputs_origin=inputs.origin if inputs is not None else None,
        source=_carried_source(study, lin, units, estimator_fn),
    )


@dataclass(frozen=True)
class _Measures:
    """The estimates' measures, internal units: covariance (eq. 5.2.3's propagation),
    worst case (eq. 5.2.2), standard uncertainties, budget and effective dof."""

    cov_q: FloatArray
    wc: FloatArray
    u: FloatArray
    bud: measures.Budget
    nu_eff: FloatArray


def _measures(lin: Linearization, allobs: ObservationBlock) -> _Measures:
    """Stage 4: covariance ``J S J^T``, worst case ``|J| b``, ``u``, the budget and
    Welch-Satterthwaite's ``nu_eff`` (GUM G.4); overflowing resolutions are refused."""
    with np.errstate(all="ignore"):
        cov_q = measures.propagate_covariance(lin.jacobian, allobs.covariance)
        wc = measures.worst_case(lin.jacobian, allobs.half_widths)
        u = measures.standard_uncertainty(cov_q)
    if not (np.all(np.isfinite(cov_q)) and np.all(np.isfinite(wc))):
        raise InvalidInput(
            "instrument",
            "the predicted errors overflow: the resolutions are "
            "far too coarse for a first-order analysis at this set-up",
        )
    bud = measures.budget(lin.jacobian, allobs.covariance, allobs.half_widths)
    nu_eff = measures.welch_satterthwaite(u, bud.standard, allobs.degrees_of_freedom)
    return _Measures(cov_q, wc, u, bud, nu_eff)


@dataclass(frozen=True)
class _Units:
    """The estimates' units and internal -> API factors ``fq``; each reading's resolution
    unit and its resolution-unit -> internal factor ``fres``."""

    estimates: list[str]
    fq: FloatArray
    resolutions: list[str]
    fres: FloatArray

    @classmethod
    def of(
        cls, study: Study, built: BuiltStudy, instrument: Instrument, inputs: InputSource | None
    ) -> _Units:
        q_units = [q.unit for q in study.estimates]
        res_units = _resolution_units(built, instrument, inputs)
        return cls(
            q_units,
            np.array([1.0 / to_internal(x) for x in q_units]),
            res_units,
            np.array([to_internal(x) for x in res_units]),
        )


def _estimates(
    study: Study,
    lin: Linearization,
    allobs: ObservationBlock,
    m: _Measures,
    units: _Units,
    coverage: float,
    thesis: FloatArray | None,
) -> tuple[EstimateResult, ...]:
    """Each estimate with its measures and budget in API units; the expanded uncertainty
    with the Student-t factor of its ``nu_eff`` (GUM G.4)."""
    fq, fres, res_units = units.fq, units.fres, units.resolutions
    out = []
    for i, q in enumerate(study.estimates):
        contribs = tuple(
            Contribution(
                observation=name,
                sensitivity=float(m.bud.sensitivity[i, j] * fq[i] * fres[j]),
                sensitivity_unit=f"{q.unit}/{res_units[j]}",
                worst_case=float(m.bud.worst_case[i, j] * fq[i]),
                standard_uncertainty=float(m.bud.standard[i, j] * fq[i]),
                variance_share=float(m.bud.variance_share[i, j]),
            )
            for j, name in enumerate(allobs.names)
        )
        kp = measures.coverage_factor(coverage, float(m.nu_eff[i]))
        out.append(
            EstimateResult(
                name=q.name,
                unit=q.unit,
                value=float(lin.q0[i] * fq[i]),
                worst_case=float(m.wc[i] * fq[i]),
                standard_uncertainty=float(m.u[i] * fq[i]),
                expanded_uncertainty=float(kp * m.u[i] * fq[i]),
                coverage=coverage,
                coverage_factor=kp,
                contributions=contribs,
                degrees_of_freedom=float(m.nu_eff[i]) if math.isfinite(m.nu_eff[i]) else None,
                thesis_intermediate=None
                if thesis is None or not math.isfinite(thesis[i])
                else float(thesis[i] * fq[i]),
            )
        )
    return tuple(out)


def _observations(
    allobs: ObservationBlock, instrument: Instrument, units: _Units
) -> tuple[ObservationResult, ...]:
    """Each reading with its resolution, bound and standard uncertainty.  An input carried
    in (a pre-calibration's estimate) is normal, and its bound is its own (the chained
    worst case), not 3 sigma; an own reading's bound follows its law."""
    fres, res_units = units.fres, units.resolutions
    dists = [instrument.distribution if k != "input" else "normal" for k in allobs.kinds]
    per_bound = [
        bound_from_resolution(1.0, d) if k != "input" else 1.0
        for d, k in zip(dists, allobs.kinds, strict=True)
    ]
    return tuple(
        ObservationResult(
            name=name,
            unit=allobs.units[j],
            kind=allobs.kinds[j],
            value=float(allobs.values[j] / to_internal(allobs.units[j])),
            resolution=float(allobs.half_widths[j] / fres[j] / per_bound[j]),
            resolution_unit=res_units[j],
            bound=float(allobs.half_widths[j] / fres[j]),
            standard_uncertainty=float(np.sqrt(allobs.covariance[j, j]) / fres[j]),
            distribution=dists[j],
        )
        for j, name in enumerate(allobs.names)
    )


def _regions(
    study: Study,
    lin: Linearization,
    allobs: ObservationBlock,
    cov_q: FloatArray,
    units: _Units,
    coverage: float,
    chi2_quantile: float | None,
    kappa: float | None,
) -> tuple[Region | None, Region | None, list[int]]:
    """The confidence ellipsoid of the study's region (seed 002) and the polyhedron
    method's, with the region's estimate indices."""
    if not study.region:
        return None, None, []
    region_idx = [study.estimate_names.index(n) for n in study.region]
    unit = units.estimates[region_idx[0]]
    f = units.fq[region_idx[0]]
    sub_cov = cov_q[np.ix_(region_idx, region_idx)]
    ellipsoid = _region(
        study.region, unit, regions.confidence_ellipsoid(sub_cov, coverage, chi2_quantile), f
    )
    zonotope = _region(
        study.region,
        unit,
        regions.zonotope_ellipsoid(lin.jacobian[region_idx], allobs.covariance, coverage, kappa),
        f,
    )
    return ellipsoid, zonotope, region_idx


def _monte_carlo(
    study: Study,
    est: Any,
    lin: Linearization,
    cov_q: FloatArray,
    units: _Units,
    monte_carlo: tuple[int, int],
    coverage: float,
    region_idx: list[int],
    deadline: float | None,
    estimator: str,
) -> MonteCarloSummary:
    """The Monte Carlo check (JCGM 101) with the real estimator ``est``, chunked and
    stopped at ``deadline``."""
    samples, seed = monte_carlo
    r = mc.run(
        est,
        lin.blocks,
        estimate=lin.q0,
        covariance=cov_q,
        samples=samples,
        seed=seed,
        probability=coverage,
        region=region_idx,
        angular=[x == "deg" for x in units.estimates],
        deadline=deadline,
    )
    return _mc_summary(study, r, units.fq, estimator)


def _rows(a: FloatArray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in a)


def _resolution_units(
    built: BuiltStudy, instrument: Instrument, inputs: InputSource | None
) -> list[str]:
    units: list[str] = []
    if inputs is not None:
        for blk in inputs.blocks:
            units += [
                "arcsec" if k in ("azimuth", "elevation", "encoder") else u
                for k, u in zip(blk.kinds, blk.units)
            ]
    units += [instrument.resolution_unit(o) for o in built.observations]
    return units


def _mc_summary(
    study: Study, r: mc.MonteCarloResult, fq: FloatArray, estimator: str
) -> MonteCarloSummary:
    names = study.estimate_names

    def per(a: FloatArray) -> dict[str, float]:
        return {n: float(a[i] * fq[i]) for i, n in enumerate(names)}

    note = (
        f" (stopped at the time limit after {r.valid_samples} of {r.samples} draws)"
        if r.stopped_early
        else ""
    )
    bad = [n for i, n in enumerate(names) if not r.adequate[i]]
    odd = [n for i, n in enumerate(names) if r.adequate[i] and not r.interval_validated[i]]
    if bad:
        message = (
            f"the first-order (linearised) result is not adequate for {bad}: its "
            "standard uncertainty or estimate disagrees with Monte Carlo; use the Monte "
            "Carlo mean, standard deviation and interval"
        )
    elif odd:
        message = (
            f"first-order standard uncertainties confirmed; for {odd} the output is not "
            "normal, so the coverage interval y +/- k u is not validated at the stated "
            "tolerance (JCGM 101, 8.2): prefer the Monte Carlo interval"
        )
    else:
        message = "first-order results validated by Monte Carlo (JCGM 101, 8.2)"
    return MonteCarloSummary(
        samples=r.samples,
        seed=r.seed,
        valid_samples=r.valid_samples,
        estimator=estimator,
        coverage=r.probability,
        mean=per(r.mean),
        standard_deviation=per(r.std),
        std_ratio={n: float(r.std_ratio[i]) for i, n in enumerate(names)},
        interval_low=per(r.interval_low),
        interval_high=per(r.interval_high),
        first_order_coverage={n: float(r.first_order_coverage[i]) for i, n in enumerate(names)},
        tolerance=per(r.tolerance),
        interval_validated={n: bool(r.interval_validated[i]) for i, n in enumerate(names)},
        adequate={n: bool(r.adequate[i]) for i, n in enumerate(names)},
        region_coverage=r.region_coverage,
        linearization_adequate=not bad,
        message=message + note,
        histogram={
            n: (
                tuple(float(x * fq[i]) for x in r.histogram_edges[i]),
                tuple(int(c) for c in r.histogram_counts[i]),
            )
            for i, n in enumerate(names)
        }
        if r.histogram_edges is not None and r.histogram_counts is not None
        else {},
    )
