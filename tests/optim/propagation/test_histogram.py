"""The Monte Carlo answer's histogram: the draws binned about the estimate, on which a
page draws the first-order normal."""

from __future__ import annotations

import numpy as np

from caldoe.optim.propagation import montecarlo as mc
from caldoe.optim.propagation.observations import ObservationBlock


def test_the_histogram_bins_the_draws_on_five_standard_uncertainties() -> None:
    """y = 2 x1 + x2 of two normal readings: every count is the draws in its bin, and the
    counts follow the first-order normal N(y, u^2) within their sampling error."""
    from scipy import stats

    block = ObservationBlock(
        names=("x1", "x2"),
        units=("mm", "mm"),
        kinds=("length", "length"),
        values=np.array([1.0, 3.0]),
        half_widths=np.array([0.3, 0.6]),
        covariance=np.diag([0.1**2, 0.2**2]),
        distributions=None,  # a multivariate normal with the covariance
    )
    u = float(np.hypot(2 * 0.1, 0.2))
    y = np.array([5.0])
    r = mc.run(
        lambda x: (2 * x[:, 0] + x[:, 1])[:, None],
        [block],
        estimate=y,
        covariance=np.array([[u**2]]),
        samples=40_000,
        seed=3,
        probability=0.95,
    )
    edges, counts = r.histogram_edges[0], r.histogram_counts[0]
    assert len(edges) == mc.HISTOGRAM_BINS + 1 and len(counts) == mc.HISTOGRAM_BINS
    np.testing.assert_allclose([edges[0], edges[-1]], [5 - 5 * u, 5 + 5 * u])
    expected = 40_000 * np.diff(stats.norm.cdf(edges, 5.0, u))
    assert counts.sum() <= 40_000 and counts.sum() > 40_000 * 0.9999
    # each bin within 5 binomial standard errors (and 3 draws) of the normal's share
    assert np.all(np.abs(counts - expected) <= 5 * np.sqrt(expected) + 3)
