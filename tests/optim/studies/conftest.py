from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.analysis import structure
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import PRECALIBRATION
from caldoe.optim.studies.base import BuiltStudy


@pytest.fixture(scope="session")
def thesis_instrument() -> Instrument:
    """The thesis lab: 3" theodolites, a ruler known to 0.1 mm."""
    return Instrument(azimuth_arcsec=3.0, elevation_arcsec=3.0, length_mm=0.1)


@pytest.fixture(scope="session")
def precal_built(thesis_instrument: Instrument) -> BuiltStudy:
    return structure(PRECALIBRATION, thesis_instrument)


def random_precal_unknowns(built: BuiltStudy, n: int, seed: int) -> np.ndarray:
    """Random valid geometries as unknown vectors (L, g1, g2, X1, Y1, Y2, R, r1), internal."""
    rng = np.random.default_rng(seed)
    rows = []
    while len(rows) < n:
        L, R = rng.uniform(500, 3000, 2)
        r1 = rng.uniform(0.1, 0.9) * R
        X1 = rng.uniform(-1800, 1800)
        Y1, Y2 = rng.uniform(500, 4000, 2)
        if abs(Y1 - Y2) > 0.8 * L:  # B nearly behind A as seen from the ruler: degenerate
            continue
        s = np.array([L, R, r1, X1, Y1, Y2])
        dom = np.asarray(built.domain(s, np.zeros(0)).full()).ravel()
        if np.all(np.isfinite(dom)) and np.all(dom > 20.0):
            g1, g2 = rng.uniform(-np.pi, np.pi, 2)
            rows.append([L, g1, g2, X1, Y1, Y2, R, r1])
    return np.array(rows)
