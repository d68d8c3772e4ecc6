"""Joint studies without a set-up to design: cross coupling (thesis 4.7, 5.6)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from caldoe.schemas.common import STUDY_DOC, Probability, Strict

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


class CompensationCheck(Strict):
    """Thesis 4.7.2: joints j and k turned together; the k encoder read."""

    joint_rotated: int = Field(ge=1, le=24, description="j.")
    joint_read: int = Field(ge=1, le=24, description="k.")
    rotation_deg: Degrees = Field(description="theta_j, degrees.")
    rotation_read_deg: Degrees = Field(description="theta_k, k's own commanded turn, degrees.")
    reading_deg: Degrees = Field(description="What k's encoder read, degrees.")
    sigma: float | None = Field(
        None, ge=-10, le=10, description="sigma_jk (default: from this request's couplings)."
    )
    sigma_std: float | None = Field(None, ge=0, le=10, description="Its standard uncertainty.")
    resolution_read_deg: Resolution | None = Field(None, description="S_k, degrees per count.")


class CrossCouplingRequest(Strict):
    """Coupling factors sigma_jk from encoder readings, and checks of their compensation."""

    study: Literal["cross_coupling"] = Field("cross_coupling", description=STUDY_DOC)
    couplings: list[CouplingMeasurement] = Field([], max_length=100)
    compensation_checks: list[CompensationCheck] = Field(
        [], max_length=100, description="Checks of the manufacturer's compensation (4.7.2)."
    )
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


class CheckOut(_Out):
    joints: str
    sigma: float
    predicted_reading_deg: float = Field(description="theta_k + sigma_jk theta_j.")
    reading_deg: float
    correction_deg: float = Field(description="Reading minus prediction: still to correct.")
    standard_uncertainty: float | None
    expanded_uncertainty: float | None
    significant: bool | None = Field(description="Beyond its expanded uncertainty?")


class CrossCouplingResponse(_Out):
    study: str
    coverage: float
    coverage_factor: float
    couplings: list[CouplingOut]
    compensation_checks: list[CheckOut] = Field(default_factory=list)


Series = list[Annotated[float, Field(ge=-1e6, le=1e6)]]
StdDeg = Annotated[float, Field(ge=1e-9, le=1e3)]


class TransmissionErrorRequest(Strict):
    """Joint angles measured against the controller's readings (5.4.2)."""

    study: Literal["transmission_error"] = Field("transmission_error", description=STUDY_DOC)
    controller_deg: Series = Field(min_length=1, max_length=100_000)
    measured_deg: Series | None = Field(None, description="The measured angles, degrees.")
    error_deg: Series | None = Field(
        None,
        min_length=1,
        max_length=100_000,
        description="Or directly measured - controller.",
    )
    error_std_deg: StdDeg | list[StdDeg] = Field(
        0.01, description="Standard uncertainty of each error (the joint_angle study's u)."
    )
    k: float | None = Field(
        None,
        gt=0,
        le=100,
        description="The harmonic k (thesis: 9/10 for joint 4, 9/5 for "
        "joint 6); fitted with A when left out.",
    )


class Branch(Strict):
    load_N: Series = Field(min_length=2, max_length=10_000, description="Loads, newtons.")
    deflection_deg: Series = Field(
        min_length=2, max_length=10_000, description="Joint angle change at each load, deg."
    )


class BacklashRequest(Strict):
    """Deflections under loads applied and removed (4.5)."""

    study: Literal["backlash"] = Field("backlash", description=STUDY_DOC)
    lever_mm: float = Field(
        ge=1e-3, le=1e5, description="Lever of the load, mm (at least 1 micrometre)."
    )
    theta_i_deg: float = Field(0.0, ge=-89, le=89, description="Joint angle, degrees.")
    loading: Branch
    unloading: Branch | None = None
    two_slope: bool = Field(
        False,
        description="Also fit each branch with two stiffnesses and the torque threshold "
        "between them (thesis 5.5.2: the PUMA's joint 3 stiffens above 100 lb in).",
    )


class TransmissionErrorResponse(_Out):
    study: str
    amplitude_deg: float = Field(description="A of K = A sin(k theta), degrees.")
    amplitude_std_deg: float
    k: float
    k_std: float | None
    correlation: float | None = Field(description="Correlation of A and k when both fitted.")
    k_fitted: bool
    chi2: float
    degrees_of_freedom: int
    residual_rms_deg: float


class BranchOut(_Out):
    intercept_deg: float
    slope_deg_per_Nm: float
    stiffness_Nm_per_deg: float
    stiffness_std: float
    residual_rms_deg: float


class TwoSlopeOut(_Out):
    below: BranchOut = Field(description="The line below the threshold.")
    above: BranchOut = Field(description="The line above it.")
    threshold_Nm: float = Field(description="The torque where the stiffness changes, N m.")
    threshold_interval_Nm: list[float] = Field(description="The two loads it lies between.")
    offset_deg: float = Field(description="The step between the two lines at the threshold.")
    residual_rms_deg: float


class BacklashResponse(_Out):
    study: str
    loading: BranchOut
    unloading: BranchOut | None
    dead_zone_deg: float | None = Field(description="Unloading minus loading intercept.")
    slope_change: float | None = Field(description="Unloading slope over loading slope.")
    loading_two_slope: TwoSlopeOut | None = Field(None, description="With two_slope.")
    unloading_two_slope: TwoSlopeOut | None = Field(None, description="With two_slope.")


#: A 3x3 covariance, its size in the schema.
Cov3 = Annotated[
    list[
        Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=3, max_length=3)]
    ],
    Field(min_length=3, max_length=3),
]


def _three_by_three(v: Cov3 | None) -> Cov3 | None:
    if v is not None and (len(v) != 3 or any(len(row) != 3 for row in v)):
        raise ValueError("must be a 3x3 matrix")
    return v


class JointOrientationIn(Strict):
    """A joint's orientation in R_f, as the joint_orientation study estimates it."""

    theta_x: float = Field(ge=-180, le=180, description="Degrees.")
    theta_y: float = Field(ge=-180, le=180, description="Degrees.")
    theta_z: float = Field(0.0, ge=-180, le=180, description="Degrees.")
    covariance: Cov3 = Field(
        default_factory=lambda: [[0.0] * 3 for _ in range(3)],
        description="3x3 covariance of (theta_x, theta_y, theta_z), deg^2.",
    )

    _square = field_validator("covariance")(_three_by_three)


class JointMisalignmentRequest(Strict):
    """Delta alpha_j and Delta theta_j from two joints' orientations (4.3.10-4.3.11)."""

    study: Literal["joint_misalignment"] = Field("joint_misalignment", description=STUDY_DOC)
    joint: JointOrientationIn = Field(description="Joint j.")
    previous: JointOrientationIn = Field(description="Joint j - 1.")
    cross_covariance: Cov3 | None = Field(
        None, description="Cov(joint, previous), deg^2, when measured together."
    )

    _cross = field_validator("cross_covariance")(_three_by_three)


class JointMisalignmentResponse(_Out):
    study: str
    relative: dict[str, float] = Field(description="theta_j - theta_(j-1), degrees.")
    relative_std: dict[str, float]
    delta_alpha_deg: float
    delta_alpha_std_deg: float
    delta_theta_deg: float
    delta_theta_std_deg: float


class CorrectionFactors(Strict):
    """One joint's running-error factors of eq. 6.1 (dimensionless)."""

    K_t: float = Field(0.0, ge=-0.5, le=0.5, description="Transmission error factor.")
    K_jc: float = Field(0.0, ge=-0.5, le=0.5, description="Joint compliance factor.")
    K_lc: float = Field(0.0, ge=-0.5, le=0.5, description="Link compliance factor.")
    K_b: float = Field(0.0, ge=-0.5, le=0.5, description="Backlash factor.")
    K_sigma: float = Field(
        0.0, ge=-0.5, le=0.5, description="Cross coupling with the next joint (0 on the last)."
    )


class RunningErrorsSpec(Strict):
    """Eq. 6.1's factors per joint and, optionally, their standard uncertainties."""

    factors: list[CorrectionFactors] = Field(min_length=1, max_length=50)
    std: list[CorrectionFactors] | None = Field(
        None, description="Standard uncertainty of each factor (same layout)."
    )


class JointCorrectionRequest(Strict):
    """Correct joint readings for the running errors (thesis eq. 6.1)."""

    study: Literal["joint_correction"] = Field("joint_correction", description=STUDY_DOC)
    readings: list[list[Annotated[float, Field(ge=-1e4, le=1e4)]]] = Field(
        min_length=1, max_length=100_000, description="Joint readings, degrees, one row a pose."
    )
    running_errors: RunningErrorsSpec
    reading_std_deg: list[Annotated[float, Field(ge=0, le=360)]] | None = Field(
        None, description="Standard uncertainty of each joint's reading, degrees."
    )


class JointCorrectionResponse(_Out):
    study: str
    corrected: list[list[float]] = Field(description="The true joint angles, degrees.")
    std: list[list[float]] = Field(description="Their standard uncertainty, degrees.")
    matrix: list[list[float]] = Field(description="A in theta = A theta_read.")
