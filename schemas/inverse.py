"""The ``inverse_kinematics`` study: request and response (degrees, mm, arc-seconds)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from caldoe.schemas.common import STUDY_DOC, Strict
from caldoe.schemas.robots import Angle, JointValues, Preset, RobotSpec

Coordinate = Annotated[float, Field(ge=-1e6, le=1e6)]


class Configuration(Strict):
    """Which of the (up to eight) solutions: seed 001 section 3.2's K1, K2, K3."""

    arm: Literal["right", "left"] = Field(
        "right", description="right: the wrist centre on the +x1 side of the shoulder."
    )
    elbow: Literal["up", "down"] = Field(
        "up", description="up: the elbow above the shoulder-wrist line (along joint 1's axis)."
    )
    wrist: Literal["positive", "negative"] = Field(
        "positive", description="positive: sin(theta5) >= 0 (six-joint robots)."
    )


class PoseTarget(Strict):
    """A world tool pose: position (mm) and, for robots of six or more joints, rotation."""

    position: tuple[Coordinate, Coordinate, Coordinate] = Field(description="x, y, z in mm.")
    rotation: list[list[Annotated[float, Field(ge=-1.0, le=1.0)]]] | None = Field(
        None,
        description="3x3 orthonormal matrix, rows; the tool axes in the world "
        "(left-handed allowed: the thesis's tool E reverses all three).",
    )


class InverseKinematicsRequest(Strict):
    """Joints that put the misaligned robot's tool at each target."""

    field_rules: ClassVar[tuple[str, ...]] = ("give either targets or target_joints, not both",)

    study: Literal["inverse_kinematics"] = Field("inverse_kinematics", description=STUDY_DOC)
    robot: Preset | RobotSpec = Field(description="The nominal robot: a preset or links.")
    link_length_mm: float | None = Field(
        None, gt=0, le=1e6, description="Link length of planar_2r and spatial_3r (default 1000)."
    )
    misalignments: dict[str, Annotated[float, Field(ge=-1e3, le=1e3)]] | None = Field(
        None,
        description="The real robot's parameter errors, e.g. {'alpha3': 0.1, 'a2': 0.5}: "
        "degrees for theta, alpha, gamma; mm for d, a.",
    )
    targets: list[PoseTarget] | None = Field(
        None, min_length=1, max_length=10_000, description="World tool poses to reach."
    )
    target_joints: list[JointValues] | None = Field(
        None,
        min_length=1,
        max_length=10_000,
        description="Or: reach where the nominal robot's tool is at these joints (degrees, "
        "mm); the answer is the command corrected for the misalignments.",
    )
    configuration: Configuration = Field(default_factory=Configuration)
    joint_limits: list[tuple[Angle, Angle]] | None = Field(
        None, description="[low, high] per joint, degrees (mm for prismatic joints)."
    )
    initial_joints: JointValues | None = Field(
        None,
        description="Start of the search (degrees, mm) instead of the closed form; needed for "
        "robots outside the PUMA, elbow and planar families.",
    )

    @model_validator(mode="after")
    def _one_kind_of_target(self) -> InverseKinematicsRequest:
        if (self.targets is None) == (self.target_joints is None):
            raise ValueError("give either targets or target_joints, not both")
        return self


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Solution(_Out):
    status: str = Field(
        description="solved, singular, unreachable, outside_limits, configuration_changed "
        "or not_converged."
    )
    joints: list[float] | None = Field(
        description="Degrees (mm); given only when the target was met."
    )
    position_error_mm: float
    orientation_error_arcsec: float
    iterations: int = Field(description="Damped Newton iterations after the seed.")
    conditioning: float = Field(
        description="Smallest over largest singular value of the Jacobian (0: singular)."
    )


class InverseKinematicsResponse(_Out):
    study: str
    robot: str
    full_pose: bool = Field(description="Position and orientation (six or more joints).")
    configuration: dict[str, str] | None = Field(
        description="The arm, elbow and wrist configuration the answers are in; null for a "
        "robot without a closed-form family, where no configuration is enforced."
    )
    seeded_by: str = Field(
        description="Where the Newton iterations started: the closed form, the initial "
        "joints, or zero joints, and whether a joint-space multistart followed for the "
        "targets the seed missed."
    )
    solutions: list[Solution]
    counts: dict[str, int] = Field(description="Targets per status.")
