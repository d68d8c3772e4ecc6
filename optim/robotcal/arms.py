"""Nominal geometry (and, where published, the mass model) of arms calibrated in the field.

Each preset is a standard Denavit-Hartenberg table as its maker publishes it, in mm and
radians, joint 1 first: ``(a, alpha, d, theta_offset)``.  The mass model, where the maker
publishes one, is each link's mass (kg) and centre of mass (mm) in its DH frame: the
gravity torques that joint compliance turns into deflections (:mod:`.model`).

* Universal Robots UR3, UR5, UR10 and their e-series: the DH tables of Universal Robots'
  "DH parameters for calculations of kinematics and dynamics" page; the UR5's
  masses and centres of mass from the same page;
* Barrett WAM (7 joints): the DH table of Barrett's WAM user manual (the shoulder at the
  base origin) and the link masses and centres of mass of Barrett's "WAM Inertial
  Specifications" (AC-02), as the WAM's own libbarrett loads them;
* PUMA 560: Craig's standard table (Corke's ``puma560`` in the Robotics Toolbox).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from caldoe.optim.errors import InvalidInput

H = math.pi / 2


@dataclass(frozen=True)
class ArmPreset:
    """A preset: DH rows ``(a_mm, alpha_rad, d_mm, theta_offset_rad)``, the masses (kg)
    and centres of mass (mm, in each link's DH frame) when published, and the source."""

    name: str
    dh: tuple[tuple[float, float, float, float], ...]
    masses: tuple[float, ...] | None = None
    coms_mm: tuple[tuple[float, float, float], ...] | None = None
    source: str = ""

    @property
    def dof(self) -> int:
        return len(self.dh)


def _ur(d1: float, a2: float, a3: float, d4: float, d5: float, d6: float) -> tuple:
    return (
        (0.0, H, d1, 0.0),
        (a2, 0.0, 0.0, 0.0),
        (a3, 0.0, 0.0, 0.0),
        (0.0, H, d4, 0.0),
        (0.0, -H, d5, 0.0),
        (0.0, 0.0, d6, 0.0),
    )


_UR_SOURCE = "Universal Robots, DH parameters for calculations of kinematics and dynamics"
PRESETS: dict[str, ArmPreset] = {
    "ur3": ArmPreset("ur3", _ur(151.9, -243.65, -213.25, 112.35, 85.35, 81.9), source=_UR_SOURCE),
    "ur5": ArmPreset(
        "ur5",
        _ur(89.159, -425.0, -392.25, 109.15, 94.65, 82.3),
        (3.7, 8.393, 2.33, 1.219, 1.219, 0.1879),
        (
            (0.0, -25.61, 1.93),
            (212.5, 0.0, 113.36),
            (150.0, 0.0, 26.5),
            (0.0, -1.8, 16.34),
            (0.0, 1.8, 16.34),
            (0.0, 0.0, -1.159),
        ),
        _UR_SOURCE,
    ),
    "ur10": ArmPreset("ur10", _ur(127.3, -612.0, -572.3, 163.941, 115.7, 92.2), source=_UR_SOURCE),
    "ur3e": ArmPreset("ur3e", _ur(151.85, -243.55, -213.2, 131.05, 85.35, 92.1), source=_UR_SOURCE),
    "ur5e": ArmPreset("ur5e", _ur(162.5, -425.0, -392.2, 133.3, 99.7, 99.6), source=_UR_SOURCE),
    "ur10e": ArmPreset(
        "ur10e", _ur(180.7, -612.7, -571.55, 174.15, 119.85, 116.55), source=_UR_SOURCE
    ),
    "wam": ArmPreset(
        "wam",
        (
            (0.0, -H, 0.0, 0.0),
            (0.0, H, 0.0, 0.0),
            (45.0, -H, 550.0, 0.0),
            (-45.0, H, 0.0, 0.0),
            (0.0, -H, 300.0, 0.0),
            (0.0, H, 0.0, 0.0),
            (0.0, 0.0, 60.0, 0.0),
        ),
        (10.768, 3.8749, 1.8023, 2.4007, 0.12376, 0.41797, 0.068648),
        (
            (-4.4342, 121.89, -0.66489),
            (-2.3698, 31.056, 15.421),
            (-38.259, 207.51, 0.03309),
            (4.9851, -0.22942, 132.72),
            (0.08921, 5.1122, 4.3582),
            (0.12262, -17.032, 24.683),
            (-0.07974, 0.16313, -3.2355),
        ),
        "Barrett WAM user manual (DH) and WAM Inertial Specifications AC-02 (masses)",
    ),
    "puma560": ArmPreset(
        "puma560",
        (
            (0.0, H, 0.0, 0.0),
            (431.8, 0.0, 0.0, 0.0),
            (20.32, -H, 150.05, 0.0),
            (0.0, H, 431.8, 0.0),
            (0.0, -H, 0.0, 0.0),
            (0.0, 0.0, 0.0, 0.0),
        ),
        (0.0, 17.4, 4.8, 0.82, 0.34, 0.09),
        (
            (0.0, 0.0, 0.0),
            (-363.8, 6.0, 227.5),
            (-20.3, -14.1, 70.0),
            (0.0, 19.0, 0.0),
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 32.0),
        ),
        "Corke, Robotics Toolbox puma560 (Armstrong et al. 1986 masses)",
    ),
}


def arm_preset(name: str) -> ArmPreset:
    """The preset called ``name`` (case-insensitive)."""
    key = name.strip().lower()
    if key not in PRESETS:
        raise InvalidInput("robot", f"unknown arm {name!r}; known: {sorted(PRESETS)}")
    return PRESETS[key]
