"""Monte Carlo check of a first-order propagation (JCGM 101 style).

The primitive observations are drawn from their stated distributions, the *real* estimator
is run on every draw, and the empirical spread and coverage are compared with the
first-order (GUM) prediction.  Adequacy follows JCGM 101 section 8: the first-order
coverage interval ``y +/- U_p`` is validated when both its end points agree with the
Monte Carlo probabilistically symmetric interval within the numerical tolerance ``delta``
(half a unit of the last of ``ndig`` significant digits of ``u(y)``).  Separately, the
*linearisation* is judged adequate when the Monte Carlo standard deviation agrees with the
first-order one within ``rel_tol`` and the Monte Carlo mean lies within ``bias_tol u`` of
the first-order estimate: an interval can fail JCGM 101's test only because the output is
not normal (a sum of a few rectangular errors) while the first-order ``u`` is right.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.measures import coverage_factor
from caldoe.optim.propagation.observations import FloatArray, ObservationBlock, sample_blocks

#: Largest number of draws a request may ask for.
MAX_SAMPLES = 2_000_000
_CHUNK = 50_000
_FIRST_CHUNK = 256
#: Bins of the histogram of each estimate's draws, and its half-width in standard
#: uncertainties.
HISTOGRAM_BINS = 40
HISTOGRAM_SPAN = 5.0


@dataclass(frozen=True)
class MonteCarloResult:
    """Outcome of a Monte Carlo check (internal units; the caller converts).

    Attributes
    ----------
    samples, seed : int
        Draws requested and the seed of ``numpy.random.default_rng``.
    valid_samples : int
        Draws for which the estimator returned finite values.
    mean, std : ndarray, shape (k,)
        Empirical mean and standard deviation of each estimate.
    covariance : ndarray, shape (k, k)
    interval_low, interval_high : ndarray, shape (k,)
        Probabilistically symmetric coverage interval at ``probability``.
    std_ratio : ndarray, shape (k,)
        Empirical over first-order standard uncertainty.
    first_order_coverage : ndarray, shape (k,)
        Fraction of draws inside the first-order interval ``y +/- k_p u``.
    region_coverage : float or None
        Fraction of draws inside the first-order confidence ellipsoid (region outputs).
    tolerance : ndarray, shape (k,)
        Tolerance of the interval check: JCGM 101's ``delta``, or three standard errors of
        the Monte Carlo end points when the run is too short to resolve ``delta``.
    interval_validated : ndarray of bool, shape (k,)
        Whether the first-order interval ``y +/- k_p u`` is validated (JCGM 101 8.2).
    adequate : ndarray of bool, shape (k,)
        Whether the linearisation is adequate (standard deviation and mean agree).
    histogram_edges : ndarray, shape (k, HISTOGRAM_BINS + 1)
        Bin edges of each estimate's draws: the estimate +/- ``HISTOGRAM_SPAN`` first-order
        standard uncertainties (of the draws' own deviation where that is 0), so the
        histogram sits on the first-order normal it is drawn against.
    histogram_counts : ndarray of int, shape (k, HISTOGRAM_BINS)
        Draws in each bin; draws outside the edges are not counted.
    """

    samples: int
    seed: int
    valid_samples: int
    probability: float
    mean: FloatArray
    std: FloatArray
    covariance: FloatArray
    interval_low: FloatArray
    interval_high: FloatArray
    std_ratio: FloatArray
    first_order_coverage: FloatArray
    region_coverage: float | None
    tolerance: FloatArray
    interval_validated: np.ndarray
    adequate: np.ndarray
    stopped_early: bool = False
    histogram_edges: FloatArray | None = None
    histogram_counts: np.ndarray | None = None


def _column_std(dev: FloatArray) -> FloatArray:
    """Sample standard deviation of each column."""
    return np.asarray(dev.std(axis=0, ddof=1), dtype=float)


def numerical_tolerance(u: float, ndig: int = 2) -> float:
    """Numerical tolerance of JCGM 101 7.9.2.

    Write ``u = c x 10^l`` with ``c`` an integer of ``ndig`` digits; ``delta = 10^l / 2``.
    """
    if not u > 0 or not math.isfinite(u):
        return 0.0
    exponent = math.floor(math.log10(u)) - (ndig - 1)
    return 0.5 * 10.0**exponent


def run(
    estimator: Callable[[FloatArray], FloatArray],
    blocks: Sequence[ObservationBlock],
    *,
    estimate: FloatArray,
    covariance: FloatArray,
    samples: int,
    seed: int,
    probability: float,
    region: Sequence[int] = (),
    ndig: int = 2,
    rel_tol: float = 0.05,
    bias_tol: float = 0.2,
    angular: Sequence[bool] | None = None,
    deadline: float | None = None,
    cost_per_sample: float = 1.0,
) -> MonteCarloResult:
    """Monte Carlo propagation through the real ``estimator`` (maps (N, n) -> (N, k)).

    ``estimate`` and ``covariance`` are the first-order results to compare against;
    ``region`` lists the outputs whose joint ellipsoid coverage is checked; ``angular``
    marks outputs whose deviations are wrapped to (-pi, pi].  With ``deadline`` (a
    ``time.monotonic()`` value) the draws stop after the chunk that passes it; the result
    then counts fewer ``valid_samples`` and says ``stopped_early``.  ``cost_per_sample``
    weighs a draw for the work limit (:func:`optim.budget.admit`): an iterative estimator
    costs more than a closed form.
    """
    if not 1 <= samples <= MAX_SAMPLES:
        raise InvalidInput("monte_carlo.samples", f"must be between 1 and {MAX_SAMPLES}")
    readings = sum(len(b.names) for b in blocks)
    budget.admit(
        "monte_carlo.samples",
        float(samples) * (readings + len(estimate)) * cost_per_sample,
        f"{samples} draws of {readings} readings through the estimator",
    )
    rng = np.random.default_rng(seed)
    chunks = []
    left = samples
    stopped = False
    size = _FIRST_CHUNK  # doubling chunks: a slow estimator meets the deadline check early,
    while left > 0:  # and the same seed always gives the same draws
        if chunks and ((deadline is not None and time.monotonic() > deadline) or budget.expired()):
            stopped = True
            break
        n = min(size, left)
        chunks.append(np.asarray(estimator(sample_blocks(blocks, rng, n)), dtype=float))
        left -= n
        size = min(2 * size, _CHUNK)
    out = np.concatenate(chunks, axis=0)
    dev = out - estimate
    if angular is not None:
        mask = np.asarray(angular, dtype=bool)
        dev[:, mask] = np.angle(np.exp(1j * dev[:, mask]))
    finite = np.all(np.isfinite(dev), axis=1)
    dev = dev[finite]
    valid = int(dev.shape[0])
    if valid < 2:
        raise InvalidInput("monte_carlo", "the estimator failed on almost every draw")
    mean_dev = dev.mean(axis=0)
    cov = np.atleast_2d(np.cov(dev, rowvar=False))
    std = np.sqrt(np.diag(cov))
    u1 = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    kp = coverage_factor(probability)
    lo_q, hi_q = np.quantile(dev, [0.5 * (1 - probability), 0.5 * (1 + probability)], axis=0)
    inside = np.abs(dev) <= kp * u1
    # JCGM 101's delta, but never below three standard errors of the Monte Carlo end points
    # themselves (a short run cannot resolve a finer tolerance; JCGM 101 7.9 would ask for
    # more draws).
    density = stats.norm.pdf(stats.norm.ppf(0.5 * (1 + probability))) / np.maximum(
        _column_std(dev), 1e-300
    )
    se_end = math.sqrt(0.5 * (1 - probability) * 0.5 * (1 + probability) / dev.shape[0]) / density
    tol = np.maximum([numerical_tolerance(x, ndig) for x in u1], 3.0 * se_end)
    d_low = np.abs(-kp * u1 - lo_q)
    d_high = np.abs(kp * u1 - hi_q)
    validated = (d_low <= tol) & (d_high <= tol)
    region_cov = None
    if region:
        idx = list(region)
        sub = covariance[np.ix_(idx, idx)]
        d2 = np.einsum("ni,ij,nj->n", dev[:, idx], np.linalg.pinv(sub), dev[:, idx])
        region_cov = float(np.mean(d2 <= stats.chi2.ppf(probability, len(idx))))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(u1 > 0, std / u1, np.where(std > 0, np.inf, 1.0))
    bias = np.abs(mean_dev)
    adequate = (np.abs(ratio - 1.0) <= rel_tol) & (bias <= bias_tol * np.maximum(u1, 1e-300))
    edges, counts = _histograms(dev, u1)
    return MonteCarloResult(
        samples=samples,
        seed=seed,
        valid_samples=valid,
        probability=probability,
        mean=estimate + mean_dev,
        std=std,
        covariance=cov,
        interval_low=estimate + lo_q,
        interval_high=estimate + hi_q,
        std_ratio=ratio,
        first_order_coverage=inside.mean(axis=0),
        region_coverage=region_cov,
        tolerance=tol,
        interval_validated=validated,
        adequate=adequate,
        stopped_early=stopped,
        histogram_edges=estimate[:, None] + edges,
        histogram_counts=counts,
    )


def _histograms(dev: FloatArray, u1: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Edges (deviations) and counts of each column's histogram, on +/- HISTOGRAM_SPAN u."""
    k = dev.shape[1]
    edges = np.empty((k, HISTOGRAM_BINS + 1))
    counts = np.zeros((k, HISTOGRAM_BINS), dtype=np.int64)
    for i in range(k):
        half = HISTOGRAM_SPAN * (u1[i] if u1[i] > 0 else float(np.max(np.abs(dev[:, i]))))
        if not half > 0:  # every draw gave the estimate exactly: one bin about it
            half = 1.0
        edges[i] = np.linspace(-half, half, HISTOGRAM_BINS + 1)
        counts[i] = np.histogram(dev[:, i], bins=edges[i])[0]
    return edges, counts
