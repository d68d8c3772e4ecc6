"""Responses of ``analyze`` and ``optimize`` (the same for every study).

Angles in degrees, lengths in mm, resolutions in arc-seconds; worst-case bounds and
uncertainties of angles in degrees.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class FieldError(BaseModel):
    """One refused field: where it is, the rule it breaks."""

    loc: list[str | int] = Field(description="Path of the field in the request body.")
    msg: str = Field(description="The rule it breaks, in words.")
    type: str = Field(description="Kind of error (pydantic's type, or 'invalid_input').")


class ErrorBody(BaseModel):
    """The body of every error answer (401, 404, 413, 422, 429, 500, 503)."""

    detail: str = Field(description="What went wrong and, where there is one, what to do.")
    errors: list[FieldError] = Field(
        default_factory=list,
        description="A refused request's (422) fields, each with its path and rule; "
        "empty for the other statuses.",
    )
    error_id: str | None = Field(
        default=None, description="A 500's id, to quote when reporting it (in the log)."
    )


class ExecutorState(Out):
    """The batch executor as the service's dispatcher last saw it."""

    status: Literal["connected", "disconnected", "stopped", "unknown"] = Field(
        description="connected: items run; disconnected: the Dask scheduler is away (items "
        "wait in the queue, and run once it is back); stopped: the dispatcher was stopped; "
        "unknown: no dispatcher has reported in the last few seconds."
    )
    workers: int = Field(description="Worker processes (Dask: live workers).")
    slots: int = Field(description="Items that may run at once (Dask: live threads).")
    error: str = Field(default="", description="Why it is disconnected, if it is.")
    age_s: float | None = Field(description="Seconds since the dispatcher's last report.")


class Health(Out):
    """``GET /v1/health``: liveness and what serves the requests."""

    status: Literal["ok", "degraded"] = Field(
        description="'ok' when the service answers and its job store takes writes; "
        "'degraded' (with the reason) while the store refuses writes: results wait in "
        "memory and are stored when it takes them again."
    )
    reason: str | None = Field(None, description="Why the service is degraded.")
    version: str = Field(description="The installed caldoe version.")
    auth: bool = Field(description="Whether requests need an API key (X-API-Key).")
    executor: Literal["local", "dask"] = Field(
        description="Where batch items run: local worker processes or a Dask cluster."
    )
    dispatching: bool = Field(
        description="Whether some process of the service dispatches batch items now (its "
        "report in the job store is fresh): the same answer from every HTTP process."
    )
    executor_state: ExecutorState
    workers_ready: int = Field(
        0,
        description="Worker processes of the answering HTTP process (its solve and light "
        "pools) that have loaded the engine; a synchronous request's time limit counts its "
        "worker's start, so a client that needs fast first answers waits for all of them.",
    )
    workers_total: int = Field(0, description="Worker processes of its solve and light pools.")


class Contribution(Out):
    """One primitive observation's share in an estimate's error."""

    observation: str = Field(description="Observation name (e.g. 'alpha_C', 'R').")
    sensitivity: float = Field(description="d estimate / d observation.")
    sensitivity_unit: str = Field(description="Unit of the sensitivity, e.g. 'mm/arcsec'.")
    worst_case: float = Field(description="|sensitivity| x resolution, estimate unit.")
    standard_uncertainty: float = Field(description="|sensitivity| x u(observation).")
    variance_share: float = Field(
        description="Share of the estimate's variance (sums to 1; "
        "correlated inputs may give negative shares)."
    )


#: What an estimate's ``unit`` says, for every answer that carries one.
UNIT_DOC = (
    "The unit of the value and of its errors in this JSON: mm for lengths, degrees for "
    "angles (the API's units, at full precision). Tables, the page and figures show an "
    "angle's errors in arc-seconds with degrees beside, and lengths under 1 mm in µm."
)


class Estimate(Out):
    value: float = Field(description="Estimate at the exact readings of the set-up.")
    unit: str = Field(description=UNIT_DOC)
    worst_case: float = Field(
        description="The thesis's worst-case linear bound, propagated exactly from every "
        "primitive reading (eq. 5.2.2 over the primitives, correlations kept)."
    )
    thesis_intermediate: float | None = Field(
        None,
        description="The worst case as the thesis's Appendix B computes it: the "
        "intermediates' own bounds (L, gamma1, gamma2; each triangulated point's X, Y, Z; the "
        "direct readings) summed as independent. An upper bound of worst_case, equal to it "
        "for the pre-calibration; what the thesis's printed figures follow. Closed form only.",
    )
    standard_uncertainty: float = Field(description="GUM standard uncertainty.")
    expanded_uncertainty: float = Field(description="k_p x standard uncertainty.")
    coverage: float = Field(description="Coverage probability p of the expanded uncertainty.")
    coverage_factor: float = Field(
        description="k_p: the normal quantile of (1 + p) / 2, or, with finite effective "
        "degrees of freedom, Student's t quantile at nu_eff truncated to an integer (GUM G.4)."
    )
    contributions: list[Contribution] = Field(description="The uncertainty budget.")
    degrees_of_freedom: float | None = Field(
        None,
        description="Effective degrees of freedom nu_eff by Welch-Satterthwaite (GUM G.4.1) "
        "from instrument.degrees_of_freedom; null when infinite (every input type B). "
        "Carried-in inputs (a pre-calibration's estimates) count as type B.",
    )


class Covariance(Out):
    names: list[str]
    matrix: list[list[float]] = Field(description="Covariance of the estimates (API units).")
    correlation: list[list[float]]


class Observation(Out):
    name: str
    unit: str
    kind: str = Field(description="'azimuth', 'elevation', 'length' or 'input'.")
    value: float = Field(description="Exact reading of the set-up.")
    resolution: float = Field(description="The resolution Delta as given.")
    resolution_unit: str
    bound: float = Field(
        description="The error bound the worst case sums, in resolution_unit: Delta for a "
        "rectangular reading, Delta/2 for a quantized one, 3 Delta (three standard "
        "deviations) for a normal one; an input's own worst case."
    )
    standard_uncertainty: float = Field(description="In resolution_unit.")
    distribution: str


class Ellipsoid(Out):
    """Confidence ellipse/ellipsoid of the region's estimates."""

    names: list[str]
    unit: str
    coverage: float = Field(description="Probability p the region is drawn for.")
    radii: list[float] = Field(description="Principal radii, largest first.")
    axes: list[list[float]] = Field(description="Unit vector of each radius's axis.")
    quantile: float | None = Field(None, description="chi2_p(n) used (analytic method).")
    kappa: float | None = Field(None, description="Multiplier used (polyhedron method).")
    method: str = Field(description="'chi_square' or 'zonotope'.")


class Histogram(Out):
    """The draws of one estimate, binned: what a page draws against the first-order
    normal N(value, u^2)."""

    edges: list[float] = Field(
        description="Bin edges, in the estimate's unit: the estimate +/- 5 first-order "
        "standard uncertainties in 40 bins."
    )
    counts: list[int] = Field(description="Draws in each bin (draws beyond the edges: none).")


class MonteCarlo(Out):
    samples: int
    seed: int
    valid_samples: int = Field(description="Draws the estimator solved.")
    estimator: str
    coverage: float
    mean: dict[str, float]
    standard_deviation: dict[str, float]
    std_ratio: dict[str, float] = Field(description="Monte Carlo over first-order u.")
    interval_low: dict[str, float] = Field(description="Probabilistically symmetric interval.")
    interval_high: dict[str, float]
    first_order_coverage: dict[str, float] = Field(
        description="Fraction of draws inside y +/- k_p u."
    )
    tolerance: dict[str, float] = Field(description="JCGM 101 numerical tolerance delta.")
    interval_validated: dict[str, bool] = Field(description="JCGM 101 8.2 on the interval.")
    adequate: dict[str, bool] = Field(description="Linearisation adequate (std and mean).")
    region_coverage: float | None = Field(None, description="Fraction inside the ellipsoid.")
    linearization_adequate: bool
    message: str
    histogram: dict[str, Histogram] = Field(
        default_factory=dict, description="Each estimate's draws, binned."
    )


class AnalyzeResponse(Out):
    study: str
    estimator: str
    setup: dict[str, float] = Field(description="The full set-up used (defaults filled in).")
    lab: dict[str, float]
    estimates: dict[str, Estimate]
    covariance: Covariance
    observations: list[Observation]
    ellipsoid: Ellipsoid | None = None
    zonotope_ellipsoid: Ellipsoid | None = None
    monte_carlo: MonteCarlo | None = None
    inputs_origin: str | None = Field(None, description="Where carried-in inputs came from.")
    precalibration: AnalyzeResponse | None = Field(
        None, description="The nested pre-calibration's own analysis."
    )
    warnings: list[str] = Field(default_factory=list)


class StartReport(Out):
    index: int
    start: dict[str, float]
    status: str
    solver_status: str
    objective_value: float | None
    setup: dict[str, float] | None
    iterations: int
    time_ms: float


class SolverReport(Out):
    status: str = Field(
        description="'optimal', 'acceptable', 'infeasible', 'not_converged', "
        "'time_limit', 'diverged' or 'error'."
    )
    starts: list[StartReport] = Field(
        description="Every start that ran, or was skipped at the time limit, in order."
    )
    successful_starts: int
    starts_planned: int = Field(description="Starts the multistart would run at most.")
    stop_reason: str = Field(description="Why the multistart stopped where it did.")
    method: str = Field(
        "ipopt", description="'ipopt' or 'sqp': the method that solved the design NLP."
    )
    hessian: str = Field(
        description="'exact' or 'limited-memory': the Hessian Ipopt used; 'bfgs' for the SQP."
    )
    iterations: int
    time_ms: float
    message: str


class ActiveConstraint(Out):
    name: str
    kind: str = Field(description="'lower_bound', 'upper_bound', 'lab' or 'domain'.")
    field: str = Field(description="The request field that sets the limit.")
    text: str
    value: float
    limit: float
    unit: str
    multiplier: float = Field(
        description="d optimal objective / d limit, objective units per "
        "unit of the limit: what relaxing it would buy."
    )


class ViolatedConstraint(Out):
    name: str
    field: str
    text: str
    violation: float
    unit: str


class OptimizeResponse(AnalyzeResponse):
    """The best set-up's analysis, plus the design's report."""

    status: str = Field(description="Same as solver.status.")
    initial: AnalyzeResponse = Field(description="Analysis of the request's own set-up.")
    solver: SolverReport
    objective_value: float | None = Field(description="At the best set-up.")
    initial_objective_value: float
    objective_units: dict[str, str] = Field(
        description="The estimates that enter the objective (weight > 0), each with the unit "
        "its error has there (mm or arcsec)."
    )
    objective_measure: Literal["worst_case", "standard", "thesis_intermediate"] = Field(
        "worst_case", description="The error measure the objective takes of each estimate."
    )
    objective_form: Literal["sum_of_squares", "max"] = Field(
        "sum_of_squares", description="Weighted sum of squares (eq. 5.2.9) or maximum."
    )
    objective_weights: dict[str, float] = Field(
        default_factory=dict,
        description="The weight of each estimate in the objective (those of objective_units): "
        "objective_value is sum(w e^2) over them for sum_of_squares, max(w e) for max.",
    )
    free: list[str]
    bounds: dict[str, tuple[float, float]]
    active_constraints: list[ActiveConstraint]
    violated_constraints: list[ViolatedConstraint]
