"""Identification of robot parameters from triangulated tool positions, and pose design
(thesis chapter 6)."""

from __future__ import annotations

from caldoe.optim.identification.identify import (
    Combination,
    Identifiability,
    Identification,
    identifiability,
    identify,
    predicted_covariance,
    whitener,
)
from caldoe.optim.identification.measurement import TheodolitePair
from caldoe.optim.identification.model import PLACEMENT, TOOL, CalibrationModel
from caldoe.optim.identification.observability import criteria, observability

__all__ = [
    "PLACEMENT",
    "TOOL",
    "CalibrationModel",
    "Combination",
    "Identifiability",
    "Identification",
    "TheodolitePair",
    "criteria",
    "identifiability",
    "identify",
    "observability",
    "predicted_covariance",
    "whitener",
]
