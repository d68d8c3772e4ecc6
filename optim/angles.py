"""Angles inside CasADi expressions (radians), shared by every measurement model."""

from __future__ import annotations

import casadi as ca


def wrap_angle(x: ca.SX) -> ca.SX:
    """``x`` wrapped to (-pi, pi], smooth (derivative 1) away from the cut."""
    return ca.atan2(ca.sin(x), ca.cos(x))
