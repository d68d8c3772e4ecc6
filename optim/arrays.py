"""The array type of the numerical core: float64 NumPy arrays (the ground floor: every
layer may name it)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
