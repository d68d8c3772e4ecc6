"""Kinematics of (misaligned) serial robots: chains, error matrix, inverse kinematics,
axes, presets."""

from __future__ import annotations

from caldoe.optim.kinematics.axes import Circle, MeasuredChain, chain_from_axes, fit_circle
from caldoe.optim.kinematics.errors import PoseError, error_matrix
from caldoe.optim.kinematics.geometry import CommonNormal, common_normal, dh_offset_and_length
from caldoe.optim.kinematics.inverse import STATUSES as IK_STATUSES
from caldoe.optim.kinematics.inverse import InverseKinematics, inverse_kinematics
from caldoe.optim.kinematics.presets import (
    KERMACK_INERTIA,
    PRESETS,
    PUMA_CONTROLLER_OFFSETS,
    PUMA_CONTROLLER_SIGNS,
    PUMA_READY,
    PUMA_THESIS,
    LinkInertia,
    preset,
    puma_joints_from_controller,
    puma_tool,
)
from caldoe.optim.robot import PARAMETERS, Link, Robot, link_transform

__all__ = [
    "IK_STATUSES",
    "KERMACK_INERTIA",
    "PARAMETERS",
    "PRESETS",
    "PUMA_CONTROLLER_OFFSETS",
    "PUMA_CONTROLLER_SIGNS",
    "PUMA_READY",
    "PUMA_THESIS",
    "Circle",
    "CommonNormal",
    "InverseKinematics",
    "Link",
    "LinkInertia",
    "MeasuredChain",
    "PoseError",
    "Robot",
    "chain_from_axes",
    "common_normal",
    "dh_offset_and_length",
    "error_matrix",
    "fit_circle",
    "inverse_kinematics",
    "link_transform",
    "preset",
    "puma_joints_from_controller",
    "puma_tool",
]
