"""Seeded space-filling starts for the multistart (scrambled Sobol, scipy.stats.qmc)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.stats import qmc

from caldoe.optim.propagation.observations import FloatArray


@lru_cache(maxsize=64)
def _unit_sobol(d: int, m: int, seed: int) -> FloatArray:
    """``2^m`` scrambled Sobol points in the unit cube (cached: the engine is set up anew
    for every draw, which costs more than a small design start)."""
    unit = qmc.Sobol(d=d, scramble=True, seed=seed).random_base2(m)
    unit.setflags(write=False)
    return unit


def sobol_points(lower: FloatArray, upper: FloatArray, n: int, seed: int) -> FloatArray:
    """``n`` points of a scrambled Sobol sequence in the box ``[lower, upper]`` (n, d).

    Dimensions with ``lower == upper`` (fixed variables) stay at that value.
    """
    d = lower.size
    if n <= 0:
        return np.zeros((0, d))
    m = int(np.ceil(np.log2(max(n, 2))))
    unit = _unit_sobol(max(d, 1), m, int(seed))[:n, :d]
    return lower + unit * (upper - lower)
