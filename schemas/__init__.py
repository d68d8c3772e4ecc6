"""pydantic v2 wire contracts shared by the service, the client and batch files."""

from __future__ import annotations

from schemas.catalogue import LabInfo, QuantityInfo, StudiesPublic, StudyInfo, VariableInfo
from schemas.common import Baseline, Instrument, MonteCarloSpec, Objective, SolverOptions
from schemas.jobs import (
    BATCH_ITEM_MODELS,
    JobCreate,
    JobPublic,
    JobsPublic,
    Progress,
    ResultLine,
)
from schemas.requests import (
    REQUEST_MODELS,
    PointRequest,
    PrecalibrationRequest,
    StudyRequest,
)
from schemas.responses import AnalyzeResponse, OptimizeResponse

__all__ = [
    "BATCH_ITEM_MODELS",
    "REQUEST_MODELS",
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
    "PrecalibrationRequest",
    "SolverOptions",
    "StudyRequest",
]
