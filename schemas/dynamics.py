"""The ``dynamics`` study: joint torques of a misaligned robot along a path (seed 003 IV.B)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from caldoe.schemas.common import STUDY_DOC, Strict
from caldoe.schemas.robots import JointValues, RobotAtPose

_Mass = Annotated[float, Field(ge=0, le=1e5)]
_Length = Annotated[float, Field(ge=-1e6, le=1e6)]
_Inertia = Annotated[float, Field(ge=-1e4, le=1e4)]


class BodySpec(Strict):
    """A rigid body fixed to a link."""

    mass_kg: _Mass = Field(description="Mass, kg.")
    com_mm: list[_Length] = Field(
        [0.0, 0.0, 0.0],
        min_length=3,
        max_length=3,
        description="Centre of mass in the link frame, mm.",
    )
    inertia_kgm2: list[_Inertia] | list[list[_Inertia]] = Field(
        [0.0, 0.0, 0.0],
        description="Inertia about the centre of mass in the link frame's axes, kg m^2: the "
        "three principal moments, or the 3x3 tensor.",
    )


class FrictionSpec(Strict):
    viscous: list[Annotated[float, Field(ge=0, le=1e6)]] = Field(
        description="Viscous friction per joint, N m s/rad (N s/m)."
    )
    coulomb: list[Annotated[float, Field(ge=0, le=1e6)]] = Field(
        description="Coulomb friction per joint, N m (N)."
    )


class DynamicsPath(Strict):
    """The motion: a straight line from the request's pose (3-joint robots), or samples."""

    end_joints: JointValues | None = Field(
        None,
        description="The line's end pose, degrees (mm): the tool moves on the straight line "
        "with the shifted-cosine time history (seed 003 Fig. III.5-III.6).",
    )
    samples: int = Field(41, ge=3, le=10_001, description="Samples at equal time steps.")
    joint_samples: list[JointValues] | None = Field(
        None,
        description="Or the joints at equal time steps, degrees (mm): rates and "
        "accelerations by second-order differences.",
    )
    duration_s: float = Field(2.0, gt=0, le=1e4, description="Duration of the motion, s.")


class MisalignmentCovariance(Strict):
    names: list[str] = Field(description="The parameters of the matrix, e.g. ['alpha2', 'a2'].")
    matrix: list[list[float]] = Field(description="Covariance in deg^2 and mm^2 (and products).")


class DriveSpec(Strict):
    """The ideal torques drive the misaligned robot: open loop, or with a joint PD law."""

    kp: list[Annotated[float, Field(ge=0, le=1e9)]] | None = Field(
        None,
        description="Proportional gain per joint on the planned joints, N m/deg (N/mm for a "
        "prismatic joint); none or zeros: open loop.",
    )
    kd: list[Annotated[float, Field(ge=0, le=1e9)]] | None = Field(
        None, description="Derivative gain per joint, N m s/deg (N s/mm)."
    )


class DynamicsRequest(RobotAtPose):
    """Torques of the ideal and the misaligned robot making the same joint motion."""

    study: Literal["dynamics"] = Field("dynamics", description=STUDY_DOC)
    misalignments: dict[str, Annotated[float, Field(ge=-1e3, le=1e3)]] = Field(
        description="Parameter name and error, e.g. {'alpha2': 1.0, 'a2': 0.25}: degrees for "
        "theta, alpha, gamma; mm for d, a."
    )
    inertia: list[BodySpec] | None = Field(
        None, description="Each link's body (kermack_3dof has seed 003 Table B.1 built in)."
    )
    payload: BodySpec | None = Field(None, description="A body carried by the last link.")
    gravity: bool = Field(True, description="Gravity along -z of the base (9.80665 m/s^2).")
    friction: FrictionSpec | None = Field(None, description="Joint friction.")
    path: DynamicsPath = Field(description="The motion.")
    misalignment_covariance: MisalignmentCovariance | None = Field(
        None, description="Uncertainty of the misalignments: the torques' uncertainty follows."
    )
    drive: DriveSpec | None = Field(
        None,
        description="Also drive the misaligned robot with the ideal robot's torques (forward "
        "dynamics) and report the path deviation that follows. The torques are interpolated "
        "linearly between the samples: more path.samples, a lower floor "
        "(drive.max_ideal_tracking_error).",
    )


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class TorqueShare(_Out):
    parameter: str
    max_deviation: list[float] = Field(description="Largest deviation per joint, N m (N).")
    max_deviation_percent: list[float] = Field(
        description="The same in percent of each joint's peak ideal torque (Table IV.1)."
    )


class TorqueSample(_Out):
    time_s: float
    joints: list[float] = Field(description="Degrees (mm).")
    torque_ideal: list[float] = Field(description="N m (N for a prismatic joint).")
    torque_misaligned: list[float]
    deviation: list[float] = Field(description="Misaligned minus ideal, N m (N).")
    deviation_percent: list[float] = Field(description="Of each joint's peak ideal torque.")
    torque_std: list[float] | None = Field(
        description="Standard uncertainty from misalignment_covariance (first order)."
    )


class DriveSample(_Out):
    time_s: float
    joint_deviation: list[float] = Field(
        description="Misaligned minus ideal robot, both driven alike, degrees (mm)."
    )
    tool_deviation_mm: float = Field(description="|tool - planned tool position|, mm.")
    kinematic_tool_deviation_mm: float = Field(
        description="The same had the misaligned robot followed the planned joints exactly."
    )


class DriveResult(_Out):
    kp: list[float] = Field(description="The gains used, N m/deg (N/mm).")
    kd: list[float] = Field(description="N m s/deg (N s/mm).")
    max_joint_deviation: list[float] = Field(description="Per joint, degrees (mm).")
    max_tool_deviation_mm: float
    max_kinematic_tool_deviation_mm: float
    max_ideal_tracking_error: list[float] = Field(
        description="How far the ideal robot under the same drive strays from its own plan, "
        "degrees (mm): the floor of the comparison (open loop it grows with the time step)."
    )
    samples: list[DriveSample]


class DynamicsResponse(_Out):
    study: str
    robot: str
    peak_torque: list[float] = Field(description="Each joint's peak |ideal torque|, N m (N).")
    max_deviation: list[float] = Field(description="Largest |deviation| per joint, N m (N).")
    max_deviation_percent: list[float] = Field(description="In percent of the peak (Fig. IV.6).")
    shares: list[TorqueShare] = Field(description="Each misalignment alone, largest first.")
    samples: list[TorqueSample]
    units: list[str] = Field(description="Each joint's torque unit.")
    drive: DriveResult | None = Field(
        None, description="With drive: the misaligned robot driven by the ideal torques."
    )
