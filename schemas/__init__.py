"""pydantic v2 wire contracts shared by the service, the client and batch files."""

from __future__ import annotations

from caldoe.schemas.calibration import (
    IdentificationRequest,
    IdentificationResponse,
    PoseDesignRequest,
    PoseDesignResponse,
)
from caldoe.schemas.catalogue import LabInfo, QuantityInfo, StudiesPublic, StudyInfo, VariableInfo
from caldoe.schemas.common import Baseline, Instrument, MonteCarloSpec, Objective, SolverOptions
from caldoe.schemas.dynamics import DynamicsRequest, DynamicsResponse
from caldoe.schemas.inverse import InverseKinematicsRequest, InverseKinematicsResponse
from caldoe.schemas.jobs import (
    BATCH_ITEM_MODELS,
    ItemProgress,
    JobCreate,
    JobPublic,
    JobsPublic,
    Progress,
    ResultLine,
)
from caldoe.schemas.joints import (
    BacklashRequest,
    BacklashResponse,
    CrossCouplingRequest,
    CrossCouplingResponse,
    JointCorrectionRequest,
    JointCorrectionResponse,
    JointMisalignmentRequest,
    JointMisalignmentResponse,
    TransmissionErrorRequest,
    TransmissionErrorResponse,
)
from caldoe.schemas.network import NetworkRequest, NetworkResponse
from caldoe.schemas.network_design import NetworkDesignRequest, NetworkDesignResponse
from caldoe.schemas.registry import REQUEST_MODELS, StudyRequest
from caldoe.schemas.requests import PointRequest, PrecalibrationRequest
from caldoe.schemas.responses import AnalyzeResponse, OptimizeResponse
from caldoe.schemas.robot_calibration import RobotCalibrationRequest, RobotCalibrationResponse
from caldoe.schemas.robots import (
    LinkSpec,
    MisalignmentRequest,
    MisalignmentResponse,
    PositioningAccuracyRequest,
    PositioningAccuracyResponse,
    RobotSpec,
)

#: The analyze response of the studies that do not answer with an AnalyzeResponse.
RESPONSE_MODELS = {
    "positioning_accuracy": PositioningAccuracyResponse,
    "misalignment": MisalignmentResponse,
    "inverse_kinematics": InverseKinematicsResponse,
    "identification": IdentificationResponse,
    "pose_design": PoseDesignResponse,
    "cross_coupling": CrossCouplingResponse,
    "transmission_error": TransmissionErrorResponse,
    "backlash": BacklashResponse,
    "joint_misalignment": JointMisalignmentResponse,
    "dynamics": DynamicsResponse,
    "joint_correction": JointCorrectionResponse,
    "network": NetworkResponse,
    "network_design": NetworkDesignResponse,
    "robot_calibration": RobotCalibrationResponse,
}

__all__ = [
    "BATCH_ITEM_MODELS",
    "REQUEST_MODELS",
    "RESPONSE_MODELS",
    "RobotCalibrationRequest",
    "RobotCalibrationResponse",
    "BacklashRequest",
    "BacklashResponse",
    "CrossCouplingRequest",
    "DynamicsRequest",
    "JointCorrectionRequest",
    "JointCorrectionResponse",
    "NetworkDesignRequest",
    "NetworkDesignResponse",
    "NetworkRequest",
    "NetworkResponse",
    "DynamicsResponse",
    "CrossCouplingResponse",
    "IdentificationRequest",
    "IdentificationResponse",
    "InverseKinematicsRequest",
    "JointMisalignmentRequest",
    "JointMisalignmentResponse",
    "InverseKinematicsResponse",
    "LinkSpec",
    "MisalignmentRequest",
    "MisalignmentResponse",
    "PositioningAccuracyResponse",
    "RobotSpec",
    "ItemProgress",
    "JobCreate",
    "JobPublic",
    "JobsPublic",
    "LabInfo",
    "Progress",
    "QuantityInfo",
    "ResultLine",
    "StudiesPublic",
    "StudyInfo",
    "VariableInfo",
    "AnalyzeResponse",
    "Baseline",
    "Instrument",
    "MonteCarloSpec",
    "Objective",
    "OptimizeResponse",
    "PointRequest",
    "PoseDesignRequest",
    "PoseDesignResponse",
    "PositioningAccuracyRequest",
    "PrecalibrationRequest",
    "SolverOptions",
    "TransmissionErrorRequest",
    "TransmissionErrorResponse",
    "StudyRequest",
]
