"""The propagation core shared by every study: sensitivities, error measures, regions, MC."""

from __future__ import annotations

from caldoe.optim.propagation.measures import (
    Budget,
    budget,
    correlation,
    coverage_factor,
    propagate_covariance,
    standard_uncertainty,
    welch_satterthwaite,
    worst_case,
)
from caldoe.optim.propagation.montecarlo import MonteCarloResult, numerical_tolerance
from caldoe.optim.propagation.montecarlo import run as monte_carlo
from caldoe.optim.propagation.observations import (
    DISTRIBUTIONS,
    ObservationBlock,
    bound_from_resolution,
    correlated_quantities,
    independent_readings,
    sample_blocks,
    stack,
    standard_from_resolution,
)
from caldoe.optim.propagation.regions import (
    Ellipsoid,
    confidence_ellipsoid,
    moment_matched_radii,
    polytope_moments,
    principal_axes,
    zonotope_ellipsoid,
    zonotope_vertices,
)
from caldoe.optim.propagation.sensitivity import estimator_jacobian, implicit_jacobian

__all__ = [
    "DISTRIBUTIONS",
    "Budget",
    "Ellipsoid",
    "MonteCarloResult",
    "ObservationBlock",
    "bound_from_resolution",
    "budget",
    "confidence_ellipsoid",
    "correlated_quantities",
    "correlation",
    "coverage_factor",
    "estimator_jacobian",
    "implicit_jacobian",
    "independent_readings",
    "moment_matched_radii",
    "monte_carlo",
    "numerical_tolerance",
    "polytope_moments",
    "principal_axes",
    "propagate_covariance",
    "sample_blocks",
    "stack",
    "standard_from_resolution",
    "standard_uncertainty",
    "welch_satterthwaite",
    "worst_case",
    "zonotope_ellipsoid",
    "zonotope_vertices",
]
