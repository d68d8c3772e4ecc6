"""Kinematics of (misaligned) serial robots: chains, error matrix, axes, presets."""

from __future__ import annotations

from optim.kinematics.chain import PARAMETERS, Link, Robot, link_transform
from optim.kinematics.errors import PoseError, error_matrix
from optim.kinematics.geometry import CommonNormal, common_normal, dh_offset_and_length
from optim.kinematics.presets import KERMACK_INERTIA, PRESETS, LinkInertia, preset

__all__ = [
    "KERMACK_INERTIA",
    "PARAMETERS",
    "PRESETS",
    "CommonNormal",
    "Link",
    "LinkInertia",
    "PoseError",
    "Robot",
    "common_normal",
    "dh_offset_and_length",
    "error_matrix",
    "link_transform",
    "preset",
]
