"""What a design answers: the optimum with its objective, each start's outcome, and the
constraints that bind it or that it breaks."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from caldoe.optim.analysis import (
    Analysis,
)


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
