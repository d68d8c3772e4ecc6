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
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.chain import InputSource
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate, evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.propagation import measures, regions
from caldoe.optim.propagation import montecarlo as mc
from caldoe.optim.propagation.intermediate import thesis_worst_case
from caldoe.optim.propagation.observations import (
    FloatArray,
    ObservationBlock,
    bound_from_resolution,
    independent_readings,
    stack,
)
from caldoe.optim.propagation.sensitivity import implicit_jacobian
from caldoe.optim.studies.base import BuiltStudy, Study, build
from caldoe.optim.units import to_internal

ESTIMATORS = ("closed_form", "least_squares")


@dataclass(frozen=True)
class Contribution:
    """One observation's share in one estimate's error (estimate units)."""

    observation: str
    sensitivity: float
    sensitivity_unit: str
    worst_case: float
    standard_uncertainty: float
    variance_share: float


@dataclass(frozen=True)
class EstimateResult:
    name: str
    unit: str
    value: float
    worst_case: float
    standard_uncertainty: float
    expanded_uncertainty: float
    coverage: float
    coverage_factor: float
    contributions: tuple[Contribution, ...]
    degrees_of_freedom: float | None = None
    """Welch-Satterthwaite's effective degrees of freedom (GUM G.4); None: infinite."""
    thesis_intermediate: float | None = None
    """The thesis's worst case (Appendix B): intermediates' bounds summed as independent
    (:mod:`optim.propagation.intermediate`); closed form only, else None."""


@dataclass(frozen=True)
class ObservationResult:
    name: str
    unit: str
    kind: str
    value: float
    resolution: float
    resolution_unit: str
    bound: float
    standard_uncertainty: float
    distribution: str


@dataclass(frozen=True)
class Region:
    """A confidence ellipse/ellipsoid of some estimates (API units)."""

    names: tuple[str, ...]
    unit: str
    radii: tuple[float, ...]
    axes: tuple[tuple[float, ...], ...]
    coverage: float
    quantile: float | None
    kappa: float | None
    method: str


@dataclass(frozen=True)
class MonteCarloSummary:
    """The Monte Carlo check in API units, per estimate name."""

    samples: int
    seed: int
    valid_samples: int
    estimator: str
    coverage: float
    mean: dict[str, float]
    standard_deviation: dict[str, float]
    std_ratio: dict[str, float]
    interval_low: dict[str, float]
    interval_high: dict[str, float]
    first_order_coverage: dict[str, float]
    tolerance: dict[str, float]
    interval_validated: dict[str, bool]
    adequate: dict[str, bool]
    region_coverage: float | None
    linearization_adequate: bool
    message: str
    histogram: dict[str, tuple[tuple[float, ...], tuple[int, ...]]]


@dataclass(frozen=True)
class Analysis:
    """Everything predicted about one set-up (API units: mm, degrees, arc-seconds)."""

    study: str
    estimator: str
    setup: dict[str, float]
    lab: dict[str, float]
    estimates: tuple[EstimateResult, ...]
    covariance_names: tuple[str, ...]
    covariance: tuple[tuple[float, ...], ...]
    correlation: tuple[tuple[float, ...], ...]
    observations: tuple[ObservationResult, ...]
    ellipsoid: Region | None
    zonotope_ellipsoid: Region | None
    monte_carlo: MonteCarloSummary | None
    warnings: tuple[str, ...]
    inputs_origin: str | None
    source: InputSource = field(repr=False, compare=False)

    def estimate(self, name: str) -> EstimateResult:
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(name)


def _resolve(
    field: str,
    kind: str,
    study: Study,
    defaults: Mapping[str, float],
    given: Mapping[str, float] | None,
) -> dict[str, float]:
    """``defaults`` overridden by ``given``, each value checked finite, unknown names refused."""
    values = dict(given or {})
    unknown = set(values) - set(defaults)
    if unknown:
        raise InvalidInput(
            f"{field}.{sorted(unknown)[0]}", f"unknown {kind}; {study.name} takes {list(defaults)}"
        )
    out = {}
    for name, default in defaults.items():
        value = float(values.get(name, default))
        if not math.isfinite(value):
            raise InvalidInput(f"{field}.{name}", "must be a finite number")
        out[name] = value
    return out


def resolve_setup(study: Study, setup: Mapping[str, float] | None) -> dict[str, float]:
    """The full set-up in API units: the request's values, study defaults for the rest."""
    defaults = {v.name: v.default for v in study.setup}
    return _resolve("setup", "setup variable", study, defaults, setup)


def resolve_lab(study: Study, lab: Mapping[str, float] | None) -> dict[str, float]:
    """Lab parameters in API units: the request's, thesis defaults for the rest."""
    defaults = {p.name: p.default for p in study.lab_parameters}
    return _resolve("lab", "lab parameter", study, defaults, lab)


def setup_vector(study: Study, setup: Mapping[str, float]) -> FloatArray:
    """Internal set-up vector (mm, rad) from API values; a variable the set-up leaves out
    (one the structure does not read) takes its default."""
    return np.array([setup.get(v.name, v.default) * to_internal(v.unit) for v in study.setup])


def lab_vector(study: Study, lab: Mapping[str, float]) -> FloatArray:
    return np.array(
        [
            lab[p.name] * (to_internal(p.unit) if p.unit == "deg" else 1.0)
            for p in study.lab_parameters
        ]
    )


def structure(
    study: Study, instrument: Instrument, options: Mapping[str, Any] | None = None
) -> BuiltStudy:
    """The built study for the options this instrument and the request imply (e.g. how
    many positions a joint is turned to)."""
    context = {"named_lengths": instrument.named_lengths, **dict(options or {})}
    return build(study, study.options_from(context))


def check_domain(built: BuiltStudy, values: FloatArray) -> None:
    """Refuse a set-up whose domain rule values are not all positive, naming the field."""
    for rule, value in zip(built.domain_rules, values):
        if not (np.isfinite(value) and value > 0):
            raise InvalidInput(rule.field, rule.text)


def _call(fn: ca.Function, *args: FloatArray) -> list[FloatArray]:
    """Evaluate a dense-output CasADi function; matrices come back shaped (column-major)."""
    with np.errstate(all="ignore"):
        flat = evaluate(fn, *args)
    out = []
    for k, x in enumerate(flat):
        rows, cols = fn.size_out(k)
        out.append(x if cols == 1 else x.reshape(cols, rows).T)
    return out


def lab_violations(
    built: BuiltStudy, s: FloatArray, b: FloatArray, lab: FloatArray, tol: float = 1e-6
) -> list[str]:
    """Names and wording of the lab constraints the set-up breaks."""
    if not built.lab_rules:
        return []
    (values,) = _call(built.lab_function, s, b, lab)
    return [f"{r.name}: {r.text}" for r, v in zip(built.lab_rules, values) if v < -tol]


def own_block(built: BuiltStudy, instrument: Instrument, m0: FloatArray) -> ObservationBlock:
    obs = built.observations
    return independent_readings(
        [o.name for o in obs],
        [o.unit for o in obs],
        [o.kind for o in obs],
        m0,
        [instrument.resolution(o) for o in obs],
        [instrument.distribution] * len(obs),
        [instrument.dof(o) for o in obs],
    )


@dataclass(frozen=True)
class Linearization:
    """Internal results of step 3: estimates, sensitivities and the primitive blocks."""

    q0: FloatArray
    jacobian: FloatArray  # (k, n_src + n_own)
    blocks: tuple[ObservationBlock, ...]
    own: ObservationBlock


def linearize(
    built: BuiltStudy,
    s: FloatArray,
    instrument: Instrument,
    inputs: InputSource | None,
    estimator: str,
) -> Linearization:
    """Check the domain, then readings, estimates and the sensitivity to every primitive."""
    if estimator not in ESTIMATORS:
        raise InvalidInput("estimator", f"must be one of {list(ESTIMATORS)}")
    b0 = inputs.values if inputs is not None else np.zeros(0)
    if estimator == "closed_form":
        domain, m0, q0, jm, jb = _call(built.at_setup_closed, s, b0)
        check_domain(built, domain)
        own = own_block(built, instrument, m0)
    else:
        domain, m0, u0, hu, hb = _call(built.at_setup_ls, s, b0)
        check_domain(built, domain)
        own = own_block(built, instrument, m0)
        du_dm, du_db = implicit_jacobian(hu, hb, _weight(own))
        q0, gu, gb = _call(built.from_unknowns, u0, b0)
        jm, jb = gu @ du_dm, gu @ du_db + gb
    if not (np.all(np.isfinite(jm)) and np.all(np.isfinite(q0))):
        raise InvalidInput("setup", "the estimator is singular at this geometry")
    if inputs is None:
        return Linearization(q0, jm, (own,), own)
    jac = np.hstack([jb @ inputs.jacobian, jm])
    return Linearization(q0, jac, (*inputs.blocks, own), own)


def _weight(own: ObservationBlock) -> FloatArray:
    std = own.standard_uncertainties
    floor = np.where(std > 0, std, np.max(std) if np.max(std) > 0 else 1.0)
    return np.diag(1.0 / floor**2)


def batch_estimator(
    built: BuiltStudy,
    s: FloatArray,
    instrument: Instrument,
    inputs: InputSource | None,
    estimator: str,
    own: ObservationBlock,
):  # type: ignore[no-untyped-def]
    """The real estimator on draws of all primitives: (N, n_src + n_own) -> (N, k)."""
    n_src = inputs.n_primitives if inputs is not None else 0
    b0 = inputs.values if inputs is not None else np.zeros(0)
    weight = _weight(own)
    angular = np.array(built.angular_observations)

    def run(draws: FloatArray) -> FloatArray:
        n = draws.shape[0]
        b = inputs.estimator(draws[:, :n_src]) if inputs is not None else np.zeros((n, 0))
        m = draws[:, n_src:]
        if estimator == "closed_form":
            return evaluate_rows(built.closed_form, m, b)[0]
        u_nominal = np.asarray(built.truth(s, b0).full(), dtype=float).ravel()
        res = solve_batch(
            built.forward, built.forward_jacobian, m, b, np.tile(u_nominal, (n, 1)), weight, angular
        )
        out = evaluate_rows(built.from_unknowns, res.u, b)[0]
        out[~res.converged] = np.nan
        return out

    return run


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
