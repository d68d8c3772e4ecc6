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
)
from caldoe.optim.identification.measurement import TheodolitePair
from caldoe.optim.identification.model import PLACEMENT, TOOL, CalibrationModel
from caldoe.optim.identification.observability import criteria, observability
from caldoe.optim.identification.whitening import SharedCovariance, whitener

__all__ = [
    "PLACEMENT",
    "SharedCovariance",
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
