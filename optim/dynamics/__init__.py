"""Rigid-body dynamics of (misaligned) serial chains: seed 003 chapters III-IV."""

from __future__ import annotations

from caldoe.optim.dynamics.rnea import GRAVITY, Body, Dynamics, Friction

__all__ = ["GRAVITY", "Body", "Dynamics", "Friction"]
