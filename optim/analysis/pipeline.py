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
from typing import Any

import numpy as np

from caldoe.optim.analysis.intermediate import thesis_worst_case
from caldoe.optim.analysis.linearize import (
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
    """Predict the estimation errors of ``study`` at one set-up.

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
    if not (0.0 < coverage < 1.0):
        raise InvalidInput("coverage", "must lie strictly between 0 and 1")
    full_setup = resolve_setup(study, setup)
    full_lab = resolve_lab(study, lab)
    if study.inputs and inputs is None:
        raise InvalidInput(
            "baseline",
            f"study {study.name!r} needs its inputs "
            f"{[q.name for q in study.inputs]} (a baseline or a pre-calibration)",
        )
    built = structure(study, instrument, options)
    s = setup_vector(study, full_setup)
    b0 = inputs.values if inputs is not None else np.zeros(0)
    lin = linearize(built, s, instrument, inputs, estimator)
    allobs = stack(lin.blocks)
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

    q_units = [q.unit for q in study.estimates]
    fq = np.array([1.0 / to_internal(x) for x in q_units])  # internal -> API
    res_units = _resolution_units(built, instrument, inputs)
    fres = np.array([to_internal(x) for x in res_units])  # resolution unit -> internal

    thesis = None
    if estimator == "closed_form":
        wc_in = inputs.worst_case if inputs is not None else np.zeros(0)
        thesis = thesis_worst_case(built, lin.own.values, b0, lin.own.half_widths, wc_in)
    estimates = []
    for i, q in enumerate(study.estimates):
        contribs = tuple(
            Contribution(
                observation=name,
                sensitivity=float(bud.sensitivity[i, j] * fq[i] * fres[j]),
                sensitivity_unit=f"{q.unit}/{res_units[j]}",
                worst_case=float(bud.worst_case[i, j] * fq[i]),
                standard_uncertainty=float(bud.standard[i, j] * fq[i]),
                variance_share=float(bud.variance_share[i, j]),
            )
            for j, name in enumerate(allobs.names)
        )
        kp = measures.coverage_factor(coverage, float(nu_eff[i]))
        estimates.append(
            EstimateResult(
                name=q.name,
                unit=q.unit,
                value=float(lin.q0[i] * fq[i]),
                worst_case=float(wc[i] * fq[i]),
                standard_uncertainty=float(u[i] * fq[i]),
                expanded_uncertainty=float(kp * u[i] * fq[i]),
                coverage=coverage,
                coverage_factor=kp,
                contributions=contribs,
                degrees_of_freedom=float(nu_eff[i]) if math.isfinite(nu_eff[i]) else None,
                thesis_intermediate=None if thesis is None else float(thesis[i] * fq[i]),
            )
        )
    cov_api = cov_q * np.outer(fq, fq)

    # an input carried in (a pre-calibration's estimate) is normal, and its bound is its
    # own (the chained worst case), not 3 sigma; an own reading's bound follows its law
    dists = [instrument.distribution if k != "input" else "normal" for k in allobs.kinds]
    per_bound = [
        bound_from_resolution(1.0, d) if k != "input" else 1.0
        for d, k in zip(dists, allobs.kinds, strict=True)
    ]
    observations = tuple(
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

    ellipsoid = zonotope = None
    region_idx: list[int] = []
    if study.region:
        region_idx = [study.estimate_names.index(n) for n in study.region]
        unit = q_units[region_idx[0]]
        f = fq[region_idx[0]]
        sub_cov = cov_q[np.ix_(region_idx, region_idx)]
        ellipsoid = _region(
            study.region, unit, regions.confidence_ellipsoid(sub_cov, coverage, chi2_quantile), f
        )
        zonotope = _region(
            study.region,
            unit,
            regions.zonotope_ellipsoid(
                lin.jacobian[region_idx], allobs.covariance, coverage, kappa
            ),
            f,
        )

    summary = None
    if monte_carlo is not None:
        samples, seed = monte_carlo
        est = batch_estimator(built, s, instrument, inputs, estimator, lin.own)
        angular = [x == "deg" for x in q_units]
        r = mc.run(
            est,
            lin.blocks,
            estimate=lin.q0,
            covariance=cov_q,
            samples=samples,
            seed=seed,
            probability=coverage,
            region=region_idx,
            angular=angular,
            deadline=deadline,
        )
        summary = _mc_summary(study, r, fq, estimator)

    warnings = tuple(
        f"the set-up breaks the lab constraint {v}"
        for v in lab_violations(built, s, b0, lab_vector(study, full_lab))
    )
    source = InputSource(
        names=study.estimate_names,
        units=tuple(q_units),
        values=lin.q0,
        blocks=lin.blocks,
        jacobian=lin.jacobian,
        estimator=batch_estimator(built, s, instrument, inputs, estimator, lin.own),
        origin=study.name,
    )
    used = set(study.used_setup(built.options))
    return Analysis(
        study=study.name,
        estimator=estimator,
        setup={k: v for k, v in full_setup.items() if k in used},  # what the model reads
        lab=full_lab,
        estimates=tuple(estimates),
        covariance_names=study.estimate_names,
        covariance=_rows(cov_api),
        correlation=_rows(measures.correlation(cov_q)),
        observations=observations,
        ellipsoid=ellipsoid,
        zonotope_ellipsoid=zonotope,
        monte_carlo=summary,
        warnings=warnings,
        inputs_origin=inputs.origin if inputs is not None else None,
        source=source,
    )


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
