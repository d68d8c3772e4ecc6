"""Joint studies without a set-up to design: cross coupling (thesis 4.7, 5.6)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from schemas.common import Probability, Strict

Degrees = Annotated[float, Field(ge=-1e5, le=1e5)]
Counts = Annotated[float, Field(ge=-1e12, le=1e12)]
Resolution = Annotated[float, Field(gt=0, le=10)]


class CouplingMeasurement(Strict):
    """Joint k's encoder read with joint j turning through theta_j, and without."""

    joint_rotated: int = Field(ge=1, le=24, description="j: the joint turned.")
    joint_read: int = Field(ge=1, le=24, description="k: the joint whose encoder is read.")
    rotation_deg: Degrees = Field(description="theta_j, degrees (5.6.3: 10).")
    reading_with_deg: Degrees | None = Field(None, description="theta_k with j turning, deg.")
    reading_without_deg: Degrees | None = Field(None, description="theta_k without, deg.")
    counts_with: Counts | None = Field(None, description="Or: encoder counts xi_k with j.")
    counts_without: Counts | None = Field(None, description="Encoder counts without j.")
    resolution_read_deg: Resolution | None = Field(
        None, description="S_k, degrees per count of joint k's encoder."
    )
    resolution_rotated_deg: Resolution | None = Field(
        None, description="S_j, degrees per count of joint j's encoder."
    )


class CrossCouplingRequest(Strict):
    """Coupling factors sigma_jk from encoder readings."""

    study: Literal["cross_coupling"] = Field(description="The study.")
    couplings: list[CouplingMeasurement] = Field(min_length=1, max_length=100)
    coverage: Probability = Field(0.95, description="Coverage of the expanded uncertainty.")


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CouplingOut(_Out):
    joints: str = Field(description="jk, e.g. '56'.")
    joint_rotated: int
    joint_read: int
    delta_deg: float = Field(description="theta_k,with - theta_k,without, degrees.")
    sigma: float = Field(description="sigma_jk, degrees of k per degree of j.")
    standard_uncertainty: float | None = Field(description="From the encoder resolutions.")
    expanded_uncertainty: float | None
    per_revolution_deg: float = Field(description="k's encoder turn per 360 deg of j.")


class CrossCouplingResponse(_Out):
    study: str
    coverage: float
    coverage_factor: float
    couplings: list[CouplingOut]
