"""Lines in space: the common normal of two joint axes and the DH parameters it implies.

For axes that are nearly parallel the common normal's feet run off along the axes (as
1 / angle): the standard DH offset grows without bound while the skew link
(seed 003 II.C) keeps its frame on a chosen physical point with a skew angle instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray


@dataclass(frozen=True)
class CommonNormal:
    foot1: FloatArray  # on axis 1
    foot2: FloatArray  # on axis 2
    length: float  # the distance between the axes
    t1: float  # foot1 = p1 + t1 u1
    t2: float  # foot2 = p2 + t2 u2
    angle: float  # between the axes, rad in [0, pi/2]


def _unit(v: FloatArray, name: str) -> FloatArray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if v.shape != (3,) or not np.isfinite(n) or n == 0:
        raise InvalidInput(name, "must be a non-zero 3-vector")
    return v / n


def common_normal(p1: FloatArray, u1: FloatArray, p2: FloatArray, u2: FloatArray) -> CommonNormal:
    """The shortest segment between the lines ``p1 + t u1`` and ``p2 + t u2``."""
    u1, u2 = _unit(u1, "axis1"), _unit(u2, "axis2")
    p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
    w = p1 - p2
    b = float(u1 @ u2)
    den = 1.0 - b * b
    if den < 1e-24:
        raise InvalidInput("axes", "the axes are parallel: their common normal is not unique")
    d, e = float(u1 @ w), float(u2 @ w)
    t1 = (b * e - d) / den
    t2 = (e - b * d) / den
    f1, f2 = p1 + t1 * u1, p2 + t2 * u2
    return CommonNormal(
        f1, f2, float(np.linalg.norm(f1 - f2)), t1, t2, float(np.arccos(min(1.0, abs(b))))
    )


def dh_offset_and_length(
    p1: FloatArray, u1: FloatArray, p2: FloatArray, u2: FloatArray
) -> tuple[float, float]:
    """Standard DH ``d`` (along axis 1, from ``p1`` to the common normal) and ``a``."""
    cn = common_normal(p1, u1, p2, u2)
    return cn.t1, cn.length
