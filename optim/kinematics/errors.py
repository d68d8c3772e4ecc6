"""The error matrix of a misaligned chain (seed 003, IV.A).

``E = sum_m dT/dp_m Delta p_m`` is the first-order change of the base-to-tool transform
caused by small misalignments ``Delta p`` of any link parameters.  Its last column gives
the position error; its rotation part ``dR`` gives the orientation error through
``R^T dR = [w]x``: the tool turns by the angle ``xi = |w|`` (seed 003 Fig. IV.3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from optim.kinematics.chain import Robot
from optim.propagation.observations import FloatArray


@dataclass(frozen=True)
class PoseError:
    """First-order error of the tool at one pose."""

    matrix: FloatArray  # E, (4, 4)
    position: FloatArray  # (3,), mm
    position_norm: float  # |E p|, mm
    rotation: FloatArray  # w, (3,), rad, in the base frame
    angle: float  # xi = |w|, rad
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
        shares=np.linalg.norm(per, axis=0),
    )
