"""Robots of the seeds, by name.

* ``planar_2r`` — seed 002 eq. (13): two revolute joints, links ``l`` (default 1000 mm);
* ``spatial_3r`` — seed 002 eq. (31): a waist joint and two parallel joints with links
  ``l`` (the paper's fourth joint does not move the hand point, so it is left out);
* ``kermack_3dof`` — seed 003 Table B.1: the three-link arm (lengths 457.2 and 431.8 mm,
  twist 90 deg on link 1) with its masses, centres of mass and inertias;
* ``puma560_thesis`` — seed 001 Fig. 3.5 and the A-matrices printed after it (twists -90,
  180, 90, -90, 90, 0 deg; a1, a2 on links 2, 3; d1, d2, d3 on links 2, 4, 6), with the
  specified values of Fig. 5.10 (a1 = 432.0, a2 = -20.3, d1 = 149.1, d2 = 432.0,
  d3 = 57.1 mm) and the tool transform E (the flange axes reversed, offset by X_t, Y_t, Z_t:
  :func:`puma_tool`).  :data:`PUMA_READY` is the READY position of Fig. 3.2: joints 1, 4, 6
  vertical and 2, 3, 5 horizontal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.robot import Link, Robot

PRESETS = ("planar_2r", "spatial_3r", "kermack_3dof", "puma560_thesis")

#: Seed 001 Fig. 5.10, "specified" column (mm).
PUMA_THESIS = {"a1": 432.0, "a2": -20.3, "d1": 149.1, "d2": 432.0, "d3": 57.1}
#: The READY position (degrees): joints 1, 4, 6 vertical; 2, 3, 5 horizontal.
PUMA_READY = (0.0, -90.0, 90.0, 0.0, 0.0, 0.0)


#: Seed 001 chapter 6 reads the PUMA's joint angles from its controller; the chain here
#: (Fig. 3.5's frames) takes ``q = sign * theta + offset`` (degrees).  Found by matching the
#: coefficient table printed with Fig. 6.4 (tests/optim/identification): every printed
#: coefficient is reproduced within its rounding.
PUMA_CONTROLLER_SIGNS = (-1.0, 1.0, -1.0, 1.0, 1.0, 1.0)
PUMA_CONTROLLER_OFFSETS = (180.0, 180.0, 180.0, 180.0, 0.0, 180.0)


def puma_joints_from_controller(theta_deg: np.ndarray) -> np.ndarray:
    """Chain joint values (rad) from the PUMA controller's angles (degrees, chapter 6)."""
    t = np.asarray(theta_deg, dtype=float)
    return np.radians(t * np.array(PUMA_CONTROLLER_SIGNS) + np.array(PUMA_CONTROLLER_OFFSETS))


def puma_tool(x_t: float = 0.0, y_t: float = 0.0, z_t: float = 0.0) -> np.ndarray:
    """The tool transform E of seed 001 section 3.4: axes reversed, offset by -X_t, -Y_t,
    -Z_t in the flange frame."""
    e = np.diag([-1.0, -1.0, -1.0, 1.0])
    e[:3, 3] = [-x_t, -y_t, -z_t]
    return e


@dataclass(frozen=True)
class LinkInertia:
    """Mass (kg), centre of mass in the link frame (mm) and principal inertias (kg m^2)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]


#: Seed 003 Table B.1, links 1-3 (the OCR drops two signs of the centre of mass; the
#: printed magnitudes are kept with the signs the table shows).
KERMACK_INERTIA = (
    LinkInertia(4.51, (0.0, 0.0, 0.0), (0.0038, 0.0038, 0.017)),
    LinkInertia(15.91, (-128.0, 0.0, 0.0), (0.1237, 0.1237, 0.9897)),
    LinkInertia(11.36, (85.0, 0.0, 0.0), (0.0074, 0.0074, 0.707)),
)


def preset(name: str, link_length_mm: float = 1000.0) -> Robot:
    """The robot called ``name``; ``link_length_mm`` sizes the two seed-002 arms."""
    if not (math.isfinite(link_length_mm) and link_length_mm > 0):
        raise InvalidInput("robot.link_length_mm", "must be a positive number")
    ell = float(link_length_mm)
    if name == "planar_2r":
        return Robot((Link(a=ell), Link(a=ell)), name=name)
    if name == "spatial_3r":
        # X = (l C2 + l C23) C1, Y = l S2 + l S23, Z = (l C2 + l C23) S1: the waist turns
        # about -Y and the arm moves in the vertical plane through Y (eq. 31).
        base = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
        return Robot((Link(alpha=-math.pi / 2), Link(a=ell), Link(a=ell)), base=base, name=name)
    if name == "kermack_3dof":
        return Robot((Link(alpha=math.pi / 2), Link(a=457.2), Link(a=431.8)), name=name)
    if name == "puma560_thesis":
        p = PUMA_THESIS
        h = math.pi / 2
        links = (
            Link(alpha=-h),
            Link(a=p["a1"], d=p["d1"], alpha=math.pi),
            Link(a=p["a2"], alpha=h),
            Link(d=p["d2"], alpha=-h),
            Link(alpha=h),
            Link(d=p["d3"]),
        )
        return Robot(links, tool=puma_tool(), name=name)
    raise InvalidInput("robot", f"unknown preset {name!r}; known: {list(PRESETS)}")
