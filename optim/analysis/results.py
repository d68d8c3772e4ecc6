"""What an analysis answers: estimates with their measures and budget, the readings, the
confidence regions and the Monte Carlo summary (internal to API units done)."""

from __future__ import annotations

from dataclasses import dataclass, field

from caldoe.optim.chain import InputSource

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
