"""Wire contract of ``robot_calibration``: a real arm calibrated from its measured poses
(mm, degrees, arc-seconds; see optim.robotcal)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from caldoe.schemas.common import STUDY_DOC, Millimetres, Strict

Name = Annotated[str, Field(min_length=1, max_length=64)]
Degrees = Annotated[float, Field(ge=-3600, le=3600)]
Xyz = Annotated[list[Millimetres], Field(min_length=3, max_length=3)]


class ArmLink(Strict):
    """One row of a DH table."""

    type: Literal["revolute", "prismatic"] = "revolute"
    convention: Literal["dh", "mdh", "skew"] = Field(
        "dh",
        description="dh: standard DH Rot(z,theta) Trans(z,d) Trans(x,a) Rot(x,alpha); mdh: "
        "Craig's modified DH Rot(x,alpha) Trans(x,a) Rot(z,theta) Trans(z,d); skew: standard "
        "DH then Rot(y,beta), Hayati's parameter for nearly parallel axes.",
    )
    theta_deg: Degrees = 0.0
    d_mm: Millimetres = 0.0
    a_mm: Millimetres = 0.0
    alpha_deg: Degrees = 0.0
    beta_deg: Degrees = 0.0


class ArmSpec(Strict):
    """The arm: a preset, or a DH table (any number of joints); a mass model for joint
    compliance."""

    field_rules = ("give a preset or links, not both",)

    preset: Literal["ur3", "ur5", "ur10", "ur3e", "ur5e", "ur10e", "wam", "puma560"] | None = Field(
        None, description="An arm whose nominal geometry is published (optim.robotcal.arms)."
    )
    links: list[ArmLink] | None = Field(None, min_length=1, max_length=20)
    name: Name = "arm"
    masses_kg: list[Annotated[float, Field(ge=0, le=10000)]] | None = Field(
        None, max_length=20, description="Each link's mass, for the gravity torques."
    )
    coms_mm: list[Xyz] | None = Field(
        None, max_length=20, description="Each link's centre of mass in its DH frame, mm."
    )

    @model_validator(mode="after")
    def _one(self) -> ArmSpec:
        if (self.preset is None) == (self.links is None):
            raise ValueError("give a preset or links, not both")
        return self


class BasePose(Strict):
    """The nominal robot base in the measuring frame: Trans(X, Y, Z) Rot(z) Rot(y) Rot(x)."""

    X_mm: Millimetres = 0.0
    Y_mm: Millimetres = 0.0
    Z_mm: Millimetres = 0.0
    rx_deg: Degrees = 0.0
    ry_deg: Degrees = 0.0
    rz_deg: Degrees = 0.0


class Transmission(Strict):
    joints: Literal["all"] | list[Annotated[int, Field(ge=1, le=20)]] = "all"
    harmonics: list[Annotated[int, Field(ge=1, le=10)]] = Field(
        default_factory=lambda: [1], min_length=1, max_length=5
    )


class TrackerMpe(Strict):
    """A tracker's spec-sheet MPE, ``A + B L``, and the distribution that turns it into a
    standard uncertainty (rectangular: MPE / sqrt 3, GUM 4.3.7; normal_95: MPE / 1.959964)."""

    mpe_um: Annotated[float, Field(gt=0, le=10000)] = 15.0
    mpe_um_per_m: Annotated[float, Field(ge=0, le=10000)] = 6.0
    distribution: Literal["rectangular", "normal_95"] = "rectangular"
    position_mm: Xyz | None = Field(
        None, description="The tracker in the measuring frame (the MPE's distances)."
    )


class Payload(Strict):
    """What the last link carries (the SMR's nest, a tool): its weight adds to the gravity
    torques of joint compliance."""

    mass_kg: Annotated[float, Field(gt=0, le=10000)]
    com_mm: Xyz = Field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        description="Its centre of mass in the last link's frame, mm.",
    )


class ValidationSpec(Strict):
    kfold: Annotated[int, Field(ge=0, le=20)] | None = Field(
        None, description="Folds of cross-validation (0: none; default 5 without holdout_csv)."
    )
    seed: int = 0
    tolerance_mm: Annotated[float, Field(gt=0, le=1000)] | None = Field(
        None, description="A positioning tolerance: the ISO 14253-1 conformity statement."
    )
    coverage_factor: Annotated[float, Field(gt=0, le=10)] = 2.0


class SelectionSpec(Strict):
    """Choose the poses to identify from, by index in poses_csv; the rest validate."""

    count: Annotated[int, Field(ge=1, le=100000)] = 30
    criterion: Literal["D", "prediction", "coverage"] = "prediction"


class RobotCalibrationRequest(Strict):
    """Calibrate an arm from its measured poses: identify, validate, export."""

    study: Literal["robot_calibration"] = Field("robot_calibration", description=STUDY_DOC)
    robot: ArmSpec
    base: BasePose | None = None
    tools: dict[Name, Xyz] | None = Field(
        None, description="Each SMR's nominal offset in the last link's frame, mm."
    )
    poses_csv: str = Field(
        min_length=1,
        max_length=20_000_000,
        description="Measured poses: pose, [target], q1_deg..qn_deg, X_mm, Y_mm, Z_mm "
        "(see examples/wam/grid.csv).",
    )
    holdout_csv: str | None = Field(None, max_length=20_000_000)
    parameters: Literal["all", "geometric"] | Annotated[list[Name], Field(min_length=1)] = "all"
    compliance: Literal["none", "diagonal", "full"] = Field(
        "none",
        description="Joint compliance under gravity: per joint, or a full symmetric matrix.",
    )
    compliance_pairs: (
        list[Annotated[list[Annotated[int, Field(ge=1, le=20)]], Field(min_length=2, max_length=2)]]
        | None
    ) = None
    transmission: Transmission | None = None
    payload: Payload | None = None
    gravity: list[Annotated[float, Field(ge=-100, le=100)]] | None = Field(
        None, min_length=3, max_length=3, description="m/s^2 in the base frame; default -z."
    )
    weighting: Literal["equal", "per_point", "instrument"] = "equal"
    sigma_mm: Annotated[float, Field(gt=0, le=100)] = 0.015
    instrument: TrackerMpe | None = None
    rank_tolerance: Annotated[float, Field(gt=0, lt=1)] = 1e-4
    prior_std: dict[Name, Annotated[float, Field(gt=0, le=1e6)]] | None = None
    snooping: bool = True
    max_rejected: Annotated[int, Field(ge=0, le=100000)] | None = None
    alpha0: Annotated[float, Field(gt=0, lt=1)] = 0.001
    alpha_global: Annotated[float, Field(gt=0, lt=1)] = 0.05
    validation: ValidationSpec | None = None
    selection: SelectionSpec | None = None


class RobotCalibrationResponse(BaseModel):
    """The calibration: parameters, identifiability, statistics, validation, exports."""

    model_config = ConfigDict(extra="allow")

    study: str
    robot: str
    status: str
    iterations: int
    poses: dict[str, int]
    parameters: list[dict[str, Any]]
    identifiability: dict[str, Any]
    statistics: dict[str, Any]
    fit: dict[str, Any]
    residuals: list[dict[str, Any]]
    rejected: list[dict[str, Any]]
    validation: dict[str, Any]
    dh_table: list[dict[str, Any]]
    dh_csv: str
    covariance: dict[str, Any]
    urdf: str
    warnings: list[str]
    elapsed_s: float
