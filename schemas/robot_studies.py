"""The robot studies on triangulated points (thesis 4.3-4.5): requests."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field

from caldoe.schemas.common import STUDY_DOC, Millimetres, Strict
from caldoe.schemas.requests import Chained

JointOrientationVar = Literal[
    "R_p", "X_c", "Y_c", "Z_c", "theta_x", "theta_y", "theta_z",
    "phi_1", "phi_2", "phi_3", "phi_4", "phi_5", "phi_6",
]  # fmt: skip


class JointOrientationSetup(Strict):
    """The circle the reference point sweeps (mm) and the joint positions (degrees)."""

    R_p: Millimetres | None = Field(None, description="Radius about the axis, mm (700).")
    X_c: Millimetres | None = Field(None, description="Centre along AB, mm (-500).")
    Y_c: Millimetres | None = Field(None, description="Centre in front of AB, mm (2500).")
    Z_c: Millimetres | None = Field(None, description="Centre height, mm (0).")
    theta_x: float | None = Field(None, ge=-5, le=5, description="True tilt about X, deg.")
    theta_y: float | None = Field(None, ge=-5, le=5, description="True tilt about Y, deg.")
    theta_z: float | None = Field(None, ge=-180, le=180, description="Zero direction, deg.")
    phi_1: float | None = Field(None, ge=-360, le=360, description="Position 1, deg (0).")
    phi_2: float | None = Field(None, ge=-360, le=360, description="Position 2, deg (90).")
    phi_3: float | None = Field(None, ge=-360, le=360, description="Position 3, deg (180).")
    phi_4: float | None = Field(None, ge=-360, le=360, description="Position 4, deg (270).")
    phi_5: float | None = Field(None, ge=-360, le=360, description="Position 5, deg (45).")
    phi_6: float | None = Field(None, ge=-360, le=360, description="Position 6, deg (135).")


class JointOrientationLab(Strict):
    min_focus_distance_mm: Millimetres | None = Field(
        None, ge=0, description="Smallest distance from either theodolite (default 1400)."
    )
    min_intersection_angle_deg: float | None = Field(
        None, ge=0, lt=180, description="Smallest angle at a sighted point (default 10)."
    )


class JointOrientationRequest(Chained):
    """Orientation of a joint axis from a point swept about it (4.3.1, 5.3.1, B.4)."""

    estimate_names: ClassVar[tuple[str, ...]] = (
        "theta_x", "theta_y", "theta_z", "X_c", "Y_c", "Z_c", "R_p",
    )  # fmt: skip

    study: Literal["joint_orientation"] = Field("joint_orientation", description=STUDY_DOC)
    positions: int = Field(4, ge=3, le=6, description="Joint positions used (phi_1..phi_n).")
    axis: Literal["z", "x", "y"] = Field(
        "z",
        description="The R_f axis the joint axis is nearly parallel to (PUMA READY: "
        "joints 1, 4, 6 along z; 2, 3, 5 horizontal).",
    )
    setup: JointOrientationSetup = Field(default_factory=JointOrientationSetup)
    lab: JointOrientationLab = Field(default_factory=JointOrientationLab)
    free: list[JointOrientationVar] | None = Field(
        None,
        description="Set-up variables to optimize (default R_p, the centre and the positions "
        "in use; the axis's own orientation is not chosen).",
    )
    bounds: dict[JointOrientationVar, tuple[float, float]] | None = Field(
        None, description="[low, high] per set-up variable (mm, deg)."
    )


JointAngleVar = Literal["X_t", "Y_t", "Z_t", "R_d", "theta"]


class JointAngleSetup(Strict):
    """The extended tool: midpoint of A1 A2 (mm), their distance, the joint angle."""

    X_t: Millimetres | None = Field(None, description="Midpoint along AB, mm (800).")
    Y_t: Millimetres | None = Field(None, description="Midpoint in front of AB, mm (1600).")
    Z_t: Millimetres | None = Field(None, description="Midpoint height, mm (0).")
    R_d: Millimetres | None = Field(None, description="Distance A1 A2, mm (600).")
    theta: float | None = Field(None, ge=-180, le=180, description="Joint angle, deg (30).")


class JointAngleRequest(Chained):
    """A joint's angle from two points on an extended tool (4.4, 5.4, B.7)."""

    estimate_names: ClassVar[tuple[str, ...]] = ("theta", "R_d")

    study: Literal["joint_angle"] = Field("joint_angle", description=STUDY_DOC)
    axis: Literal["z", "x", "y"] = Field("z", description="The R_f axis the joint is along.")
    setup: JointAngleSetup = Field(default_factory=JointAngleSetup)
    lab: JointOrientationLab = Field(default_factory=JointOrientationLab)
    free: list[JointAngleVar] | None = Field(
        None, description="Set-up variables to optimize (default the tool: X_t, Y_t, Z_t, R_d)."
    )
    bounds: dict[JointAngleVar, tuple[float, float]] | None = Field(
        None,
        description="[low, high] per variable (default 100 <= R_d <= 1500, "
        "Y_opt <= Y_t <= 4000 mm).",
    )


JointStiffnessVar = Literal["load_N", "L_j", "theta_i", "X_t", "Y_t", "Z_t", "R_d", "K"]


class JointStiffnessSetup(Strict):
    """The load, its lever, the joint angle, the extended tool and the true stiffness."""

    load_N: float | None = Field(None, gt=0, le=1e5, description="The load, newtons (100).")
    L_j: Millimetres | None = Field(None, description="Lever about the joint centre, mm (500).")
    theta_i: float | None = Field(None, ge=-89, le=89, description="Joint angle, deg (0).")
    X_t: Millimetres | None = Field(None, description="Tool midpoint along AB, mm (800).")
    Y_t: Millimetres | None = Field(None, description="Tool midpoint in front of AB (1600).")
    Z_t: Millimetres | None = Field(None, description="Tool midpoint height, mm (0).")
    R_d: Millimetres | None = Field(None, description="Distance A1 A2, mm (600).")
    K: float | None = Field(
        None,
        gt=0,
        le=1e7,
        description="True stiffness, N*m/deg (default 448.6: PUMA joint 4 below 45 lb*in, "
        "thesis 5.5.2: 2.275e5 lb*in/rad).",
    )


class JointStiffnessLab(JointOrientationLab):
    max_torque_Nm: float | None = Field(
        None, gt=0, le=1e6, description="Maximum static torque of the joint, N*m (100)."
    )


class JointStiffnessRequest(Chained):
    """A joint's stiffness from the deflection under a known load (4.5, 5.5)."""

    estimate_names: ClassVar[tuple[str, ...]] = ("K",)

    study: Literal["joint_stiffness"] = Field("joint_stiffness", description=STUDY_DOC)
    axis: Literal["z", "x", "y"] = Field("y", description="The R_f axis the joint is along.")
    setup: JointStiffnessSetup = Field(default_factory=JointStiffnessSetup)
    lab: JointStiffnessLab = Field(default_factory=JointStiffnessLab)
    free: list[JointStiffnessVar] | None = Field(
        None, description="Set-up variables to optimize (default all but K)."
    )
    bounds: dict[JointStiffnessVar, tuple[float, float]] | None = Field(
        None, description="[low, high] per variable (N, mm, deg)."
    )


LinkParametersVar = Literal[
    "X_c1", "Y_c1", "Z_c1", "R_1", "R_2", "R_3", "R_4", "R_5", "R_6", "sweep",
]  # fmt: skip


class LinkParametersSetup(Strict):
    """Where the PUMA stands (mm), the reference points' radii (mm) and the sweep (deg)."""

    X_c1: Millimetres | None = Field(None, description="Base along AB, mm (800).")
    Y_c1: Millimetres | None = Field(None, description="Base in front of AB, mm (2500).")
    Z_c1: Millimetres | None = Field(None, description="Base height, mm (-500).")
    R_1: Millimetres | None = Field(None, description="Joint 1 point radius, mm (600).")
    R_2: Millimetres | None = Field(None, description="Joint 2 point radius, mm (600).")
    R_3: Millimetres | None = Field(None, description="Joint 3 point radius, mm (600).")
    R_4: Millimetres | None = Field(None, description="Joint 4 point radius, mm (600).")
    R_5: Millimetres | None = Field(None, description="Joint 5 point radius, mm (600).")
    R_6: Millimetres | None = Field(None, description="Joint 6 point radius, mm (600).")
    sweep: float | None = Field(None, gt=0, le=170, description="Half sweep, deg (60).")


class LinkParametersRequest(Chained):
    """PUMA 560 joint centres, link lengths and offsets (4.3.2, 5.3.2, A.3, B.5-B.6)."""

    estimate_names: ClassVar[tuple[str, ...]] = (
        "a1", "a2", "d1", "d2", "d3",
        *(f"{c}_c{j}" for j in range(1, 7) for c in "XYZ"),
    )  # fmt: skip

    study: Literal["link_parameters"] = Field("link_parameters", description=STUDY_DOC)
    misalignments: dict[str, Annotated[float, Field(ge=-50, le=50)]] | None = Field(
        None,
        description="Errors of the PUMA's chain parameters (theta2, a3, alpha4, gamma2, ...: "
        "degrees, mm) that make the robot measured.",
    )
    setup: LinkParametersSetup = Field(default_factory=LinkParametersSetup)
    lab: JointOrientationLab = Field(default_factory=JointOrientationLab)
    free: list[LinkParametersVar] | None = Field(None, description="Default all.")
    bounds: dict[LinkParametersVar, tuple[float, float]] | None = Field(
        None,
        description="[low, high] (default the thesis lab: 100 <= R_j <= 1200, "
        "Y_opt <= Y_c1 <= 4000 mm).",
    )
