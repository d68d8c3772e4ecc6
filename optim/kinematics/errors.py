"""The error matrix of a misaligned chain (seed 003, IV.A).

``E = sum_m dT/dp_m Delta p_m`` is the first-order change of the base-to-tool transform
caused by small misalignments ``Delta p`` of any link parameters.  Its last column gives
the position error.  Its rotation part ``dR`` gives two orientation errors:

* the rotation ``w`` of the tool, ``R^T dR = [w]x``, and its angle ``|w|``;
* seed 003's ``xi`` (Fig. IV.3): the signed angle by which the tool's x axis (``x_3`` of the
  three-link arm) leaves the plane it lies in on the ideal robot, the plane through the
  base's z axis and the ideal x axis.  The actual axis is ``x + E[:3, 0]`` (the seed's
  ``Delta l, Delta m, Delta n`` are ``E_11, E_21, E_31``); for an arm at ``theta_1 = 0``
  the plane is the x-z plane and ``xi`` is ``E_21`` to first order.  It changes sign
  where the axis passes through the plane (Fig. IV.4), and it is undefined (None) where
  the ideal x axis lies along the base's z axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.robot import Robot


@dataclass(frozen=True)
class PoseError:
    """First-order error of the tool at one pose."""

    matrix: FloatArray  # E, (4, 4)
    position: FloatArray  # (3,), mm
    position_norm: float  # |E p|, mm
    rotation: FloatArray  # w, (3,), rad, in the base frame
    angle: float  # |w|, rad
    xi: float | None  # seed 003's signed out-of-plane angle of the tool's x axis, rad
    shares: FloatArray  # each misalignment's position error alone, (n_p,), mm


def error_matrix(robot: Robot, q: Sequence[float], delta_p: FloatArray) -> PoseError:
    """``E_n = sum_m dT_n/dp_m Delta p_m`` at joint values ``q`` (seed 003 IV.A)."""
    qa = robot._q(q)
    p0 = robot.nominal_parameters
    d = np.asarray(robot.functions["dT_dp"](qa, p0).full(), dtype=float)  # (16, n_p)
    dp = np.asarray(delta_p, dtype=float)
    e = (d @ dp).reshape(4, 4, order="F")
    t = robot.fk(qa)
    skew = t[:3, :3].T @ e[:3, :3]
    w_tool = 0.5 * np.array(
        [skew[2, 1] - skew[1, 2], skew[0, 2] - skew[2, 0], skew[1, 0] - skew[0, 1]]
    )
    w = t[:3, :3] @ w_tool
    per = d[12:15, :] * dp  # position columns of each parameter's contribution
    return PoseError(
        matrix=e,
        position=e[:3, 3],
        position_norm=float(np.linalg.norm(e[:3, 3])),
        rotation=w,
        angle=float(np.linalg.norm(w)),
        xi=out_of_plane_angle(robot, t, e),
        shares=np.linalg.norm(per, axis=0),
    )


def out_of_plane_angle(robot: Robot, t: FloatArray, e: FloatArray) -> float | None:
    """Seed 003 Fig. IV.3's ``xi`` (rad): the signed angle of the actual tool x axis
    ``x + E[:3, 0]`` out of the plane through the base z axis and the ideal ``x`` (its
    normal ``z_0 x x``, so that at ``theta_1 = 0`` ``xi`` is ``+E_21`` to first order).
    ``None`` where ``x`` lies along ``z_0`` and the plane is undefined."""
    x = t[:3, 0]
    z0 = np.asarray(robot.base, dtype=float)[:3, 2]
    normal = np.cross(z0, x)
    size = float(np.linalg.norm(normal))
    if size < 1e-9:
        return None
    actual = x + e[:3, 0]
    return float(np.arcsin(np.clip(normal @ actual / (size * np.linalg.norm(actual)), -1, 1)))
