"""pydantic v2 wire contracts shared by the service, the client and batch files."""

from __future__ import annotations

from schemas.common import Baseline, Instrument, MonteCarloSpec, Objective, SolverOptions
from schemas.requests import (
    REQUEST_MODELS,
    PointRequest,
    PrecalibrationRequest,
    StudyRequest,
)
from schemas.responses import AnalyzeResponse, OptimizeResponse

__all__ = [
    "REQUEST_MODELS",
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
