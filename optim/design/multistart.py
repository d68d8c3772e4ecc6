"""Seeded space-filling starts for the multistart (scrambled Sobol, scipy.stats.qmc)."""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc

from optim.propagation.observations import FloatArray


def sobol_points(lower: FloatArray, upper: FloatArray, n: int, seed: int) -> FloatArray:
    """``n`` points of a scrambled Sobol sequence in the box ``[lower, upper]`` (n, d).

    Dimensions with ``lower == upper`` (fixed variables) stay at that value.
    """
    d = lower.size
    if n <= 0:
        return np.zeros((0, d))
    m = int(np.ceil(np.log2(max(n, 2))))
    unit = qmc.Sobol(d=max(d, 1), scramble=True, seed=seed).random_base2(m)[:n, :d]
    return lower + unit * (upper - lower)
