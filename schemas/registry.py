"""Every study's request model, by study name (the service, the client and batch files
read this)."""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import BaseModel, Field

from caldoe.schemas.calibration import IdentificationRequest, PoseDesignRequest
from caldoe.schemas.dynamics import DynamicsRequest
from caldoe.schemas.inverse import InverseKinematicsRequest
from caldoe.schemas.joints import (
    BacklashRequest,
    CrossCouplingRequest,
    JointCorrectionRequest,
    JointMisalignmentRequest,
    TransmissionErrorRequest,
)
from caldoe.schemas.network import NetworkRequest
from caldoe.schemas.network_design import NetworkDesignRequest
from caldoe.schemas.requests import LinkComplianceRequest, PointRequest, PrecalibrationRequest
from caldoe.schemas.robot_calibration import RobotCalibrationRequest
from caldoe.schemas.robot_studies import (
    JointAngleRequest,
    JointOrientationRequest,
    JointStiffnessRequest,
    LinkParametersRequest,
)
from caldoe.schemas.robots import MisalignmentRequest, PositioningAccuracyRequest

REQUEST_MODELS: dict[str, type[BaseModel]] = {
    "precalibration": PrecalibrationRequest,
    "point": PointRequest,
    "joint_orientation": JointOrientationRequest,
    "joint_angle": JointAngleRequest,
    "joint_stiffness": JointStiffnessRequest,
    "link_parameters": LinkParametersRequest,
    "link_compliance": LinkComplianceRequest,
    "positioning_accuracy": PositioningAccuracyRequest,
    "misalignment": MisalignmentRequest,
    "inverse_kinematics": InverseKinematicsRequest,
    "identification": IdentificationRequest,
    "pose_design": PoseDesignRequest,
    "cross_coupling": CrossCouplingRequest,
    "transmission_error": TransmissionErrorRequest,
    "backlash": BacklashRequest,
    "joint_misalignment": JointMisalignmentRequest,
    "dynamics": DynamicsRequest,
    "joint_correction": JointCorrectionRequest,
    "network": NetworkRequest,
    "network_design": NetworkDesignRequest,
    "robot_calibration": RobotCalibrationRequest,
}

StudyRequest = Annotated[
    Union[tuple(REQUEST_MODELS.values())],  # type: ignore[valid-type]  # noqa: UP007
    Field(discriminator="study"),
]
