"""Sweeps: a study request's errors over one set-up variable, or two on a grid.

The request is the study's own (``analyze``/``optimize``) with a ``sweep`` block; the
answer gives every point's estimates (value, worst case, standard uncertainty) and marks
the points outside the model's domain or the lab.
"""

from __future__ import annotations

from typing import Annotated, ClassVar

from pydantic import BaseModel, ConfigDict, Field, model_validator

from caldoe.schemas.common import Strict

_Value = Annotated[float, Field(ge=-1e7, le=1e7)]


class SweepAxis(Strict):
    """A swept set-up variable: explicit ``values``, or ``start``, ``stop`` and ``num``
    evenly spaced (API units: mm, degrees, N)."""

    field_rules: ClassVar[tuple[str, ...]] = (
        "give one tied_ratio per tied variable",
        "give values, or start, stop and num",
        "give values or a range, not both",
    )

    name: str = Field(max_length=40, description="The set-up variable, e.g. 'L' or 'R_p'.")
    values: list[_Value] | None = Field(None, min_length=1, max_length=10_000)
    start: _Value | None = None
    stop: _Value | None = None
    num: int | None = Field(None, ge=1, le=10_000, description="Points from start to stop.")
    tied: list[str] = Field(
        default_factory=list,
        max_length=12,
        description="Set-up variables that take the same values (e.g. Y2 with Y1: both "
        "theodolites' distance from the ruler; R_2..R_6 with R_1).",
    )
    tied_ratio: list[Annotated[float, Field(gt=-1e3, lt=1e3)]] | None = Field(
        None,
        description="Per tied variable, its value over the axis's (default 1 each): r1 at "
        "half of R is tied ['r1'] with tied_ratio [0.5].",
    )

    @model_validator(mode="after")
    def _ratios_match(self) -> SweepAxis:
        if self.tied_ratio is not None and len(self.tied_ratio) != len(self.tied):
            raise ValueError("give one tied_ratio per tied variable")
        return self

    @model_validator(mode="after")
    def _one_form(self) -> SweepAxis:
        ranged = (self.start, self.stop, self.num)
        if self.values is None and None in ranged:
            raise ValueError("give values, or start, stop and num")
        if self.values is not None and any(x is not None for x in ranged):
            raise ValueError("give values or a range, not both")
        return self

    def points(self) -> list[float]:
        if self.values is not None:
            return list(self.values)
        assert self.start is not None and self.stop is not None and self.num is not None
        if self.num == 1:
            return [self.start]
        step = (self.stop - self.start) / (self.num - 1)
        return [self.start + i * step for i in range(self.num)]


class SweepSpec(Strict):
    """What ``sweep`` varies; the rest of the request stays as given."""

    axes: list[SweepAxis] = Field(
        min_length=1, max_length=2, description="One variable, or two on a grid."
    )
    optimize_rest: bool = Field(
        False,
        description="Re-optimize the other free variables at each point (warm-started from "
        "the neighbour): the best error reachable for each swept value.",
    )


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SweepEstimate(_Out):
    value: float
    worst_case: float
    standard_uncertainty: float
    thesis_intermediate: float | None = Field(
        None, description="The thesis's Appendix B worst case (closed form only)."
    )


class SweepPointOut(_Out):
    values: dict[str, float] = Field(description="The swept variables' values at the point.")
    status: str = Field(
        description="'ok'; 'lab' (computed, a lab rule breaks); 'domain' (outside the model's "
        "domain: no errors); 'singular'; 'not_run' (the time limit came first); with "
        "optimize_rest a design status such as 'infeasible'."
    )
    rules: list[str] = Field(description="The rules the point breaks.")
    estimates: dict[str, SweepEstimate] | None
    setup: dict[str, float] = Field(description="The whole set-up at the point.")
    objective_value: float | None = Field(None, description="With optimize_rest.")


class SweepAxisOut(_Out):
    name: str
    values: list[float]
    tied: list[str] = Field(default_factory=list)
    tied_ratio: list[float] = Field(default_factory=list)


class SweepResponse(_Out):
    study: str
    estimator: str
    axes: list[SweepAxisOut]
    units: dict[str, str] = Field(
        description="Each estimate's unit in this JSON: mm for lengths, degrees for angles "
        "(tables and figures show an angle's errors in arc-seconds, degrees beside)."
    )
    optimize_rest: bool
    points: list[SweepPointOut] = Field(
        description="Row-major over the axes: the last axis varies fastest."
    )
    time_ms: float
    complete: bool = Field(description="False: the time limit stopped the sweep.")
    message: str
