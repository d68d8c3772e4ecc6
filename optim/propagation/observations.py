"""Primitive observations: their values, worst-case half-widths, covariance and sampling.

A *block* is a group of primitive observations that are sampled together: independent
instrument readings (each with its own distribution), or correlated quantities carried in
from another study (a multivariate normal with a full covariance).  Blocks are stacked to
form the primitive observation vector ``m`` of a study, with a block-diagonal covariance.

All values are internal units (mm, rad).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from caldoe.optim.arrays import FloatArray as FloatArray  # the layers above find it here
from caldoe.optim.errors import InvalidInput

#: Distributions a resolution ``Delta`` may be read as (the GUM's type-B evaluations).
DISTRIBUTIONS = ("rectangular", "quantization", "normal")


def standard_from_resolution(delta: float, distribution: str) -> float:
    """Standard uncertainty of a reading with resolution ``delta`` (GUM 4.3.7, 4.3.9).

    ``rectangular``: the error lies in ``[-delta, +delta]``, so ``u = delta / sqrt(3)``;
    ``quantization``: a reading step ``delta``, error in ``[-delta/2, +delta/2]``, so
    ``u = delta / sqrt(12)``; ``normal``: ``delta`` is the standard deviation itself.
    """
    if distribution == "rectangular":
        return delta / math.sqrt(3.0)
    if distribution == "quantization":
        return delta / math.sqrt(12.0)
    if distribution == "normal":
        return delta
    raise InvalidInput("instrument.distribution", f"must be one of {DISTRIBUTIONS}")


#: A normal reading has no bound: its worst case is taken at this many standard deviations
#: (a normal error exceeds 3 sigma with probability 0.27 %).
NORMAL_BOUND_SIGMAS = 3.0


def bound_from_resolution(delta: float, distribution: str) -> float:
    """The bound of a reading's error, which the worst case sums (thesis eq. 5.2.5 uses the
    resolution as the bound, which is the ``rectangular`` reading):

    ``rectangular``: ``delta`` (the error lies in ``[-delta, +delta]``); ``quantization``:
    ``delta / 2`` (a reading step ``delta`` rounds to within half a step); ``normal``: no
    bound exists, so :data:`NORMAL_BOUND_SIGMAS` standard deviations, ``3 delta``.
    """
    if distribution == "rectangular":
        return delta
    if distribution == "quantization":
        return delta / 2.0
    if distribution == "normal":
        return NORMAL_BOUND_SIGMAS * delta
    raise InvalidInput("instrument.distribution", f"must be one of {DISTRIBUTIONS}")


def _sample_errors(rng: np.random.Generator, bound: FloatArray, dist: str, n: int) -> FloatArray:
    """Errors within their bounds (uniform) or, for ``normal``, with sigma = bound / 3."""
    if dist == "normal":
        return rng.standard_normal(size=(n, bound.size)) * (bound / NORMAL_BOUND_SIGMAS)
    return rng.uniform(-1.0, 1.0, size=(n, bound.size)) * bound


@dataclass(frozen=True)
class ObservationBlock:
    """A group of primitive observations.

    Attributes
    ----------
    names, units, kinds : tuple of str, length n
        Observation names (``"alpha_C"``), API units (``"deg"``, ``"mm"``) and kinds
        (``"azimuth"``, ``"elevation"``, ``"length"``, ``"input"``).
    values : ndarray, shape (n,)
        Nominal (exact) values, internal units.
    half_widths : ndarray, shape (n,)
        Bounds of the errors, which the thesis's linear worst-case measure sums (internal
        units): the resolution for a rectangular reading, half of it for a quantized one,
        three standard deviations for a normal one (:func:`bound_from_resolution`).
    covariance : ndarray, shape (n, n)
        Covariance of the observation errors, internal units.
    distributions : tuple of str or None
        Per-observation distribution for independent readings; ``None`` means the block is
        a multivariate normal with ``covariance``.
    dof : ndarray, shape (n,), or None
        Degrees of freedom of each standard uncertainty; ``None`` (or ``inf``) is type B.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    kinds: tuple[str, ...]
    values: FloatArray
    half_widths: FloatArray
    covariance: FloatArray
    distributions: tuple[str, ...] | None
    dof: FloatArray | None = None

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def degrees_of_freedom(self) -> FloatArray:
        """Per observation, ``inf`` where type B."""
        return np.full(self.size, np.inf) if self.dof is None else np.asarray(self.dof)

    @property
    def standard_uncertainties(self) -> FloatArray:
        return np.sqrt(np.diag(self.covariance))

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` realisations of the observations, shape ``(n, size)``."""
        if self.distributions is None:
            chol = _psd_factor(self.covariance)
            return self.values + rng.standard_normal(size=(n, self.size)) @ chol.T
        out = np.empty((n, self.size))
        for dist in set(self.distributions):
            idx = np.array([i for i, d in enumerate(self.distributions) if d == dist])
            out[:, idx] = _sample_errors(rng, self.half_widths[idx], dist, n)
        return self.values + out


def _psd_factor(cov: FloatArray) -> FloatArray:
    """A factor ``F`` with ``F F^T = cov`` for a symmetric positive semi-definite ``cov``."""
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    return np.asarray(v * np.sqrt(np.clip(w, 0.0, None)), dtype=float)


def independent_readings(
    names: Sequence[str],
    units: Sequence[str],
    kinds: Sequence[str],
    values: Sequence[float],
    resolutions: Sequence[float],
    distributions: Sequence[str],
    dof: Sequence[float] | None = None,
) -> ObservationBlock:
    """A block of independent instrument readings with their resolutions (the ``delta``
    of each distribution; the block holds the bounds and the variances they imply)."""
    delta = np.asarray(resolutions, dtype=float)
    std = np.array([standard_from_resolution(d, s) for d, s in zip(delta, distributions)])
    bound = np.array([bound_from_resolution(d, s) for d, s in zip(delta, distributions)])
    return ObservationBlock(
        names=tuple(names),
        units=tuple(units),
        kinds=tuple(kinds),
        values=np.asarray(values, dtype=float),
        half_widths=bound.reshape(delta.shape),
        covariance=np.diag(std**2),
        distributions=tuple(distributions),
        dof=None if dof is None else np.asarray(dof, dtype=float),
    )


def correlated_quantities(
    names: Sequence[str],
    units: Sequence[str],
    values: Sequence[float],
    covariance: FloatArray,
    half_widths: Sequence[float] | None = None,
) -> ObservationBlock:
    """A block of correlated normal quantities (e.g. L, gamma1, gamma2 from a pre-calibration).

    Without stated worst-case bounds, each quantity's bound is taken as ``sqrt(3) u``, the
    half-width of the rectangular distribution with the same standard uncertainty.
    """
    cov = np.asarray(covariance, dtype=float)
    n = len(names)
    if cov.shape != (n, n):
        raise InvalidInput("covariance", f"must be a {n}x{n} matrix, got shape {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise InvalidInput("covariance", "must contain finite numbers only")
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-300):
        raise InvalidInput("covariance", "must be symmetric")
    if np.linalg.eigvalsh(0.5 * (cov + cov.T)).min() < -1e-12 * max(1.0, np.abs(cov).max()):
        raise InvalidInput("covariance", "must be positive semi-definite")
    hw = np.sqrt(3.0 * np.clip(np.diag(cov), 0, None)) if half_widths is None else half_widths
    return ObservationBlock(
        names=tuple(names),
        units=tuple(units),
        kinds=tuple("input" for _ in names),
        values=np.asarray(values, dtype=float),
        half_widths=np.asarray(hw, dtype=float),
        covariance=cov,
        distributions=None,
    )


def stack(blocks: Sequence[ObservationBlock]) -> ObservationBlock:
    """Concatenate blocks into one primitive vector with a block-diagonal covariance.

    The stacked block keeps no single distribution; sample it with :func:`sample_blocks`.
    """
    n = sum(b.size for b in blocks)
    cov = np.zeros((n, n))
    i = 0
    for b in blocks:
        cov[i : i + b.size, i : i + b.size] = b.covariance
        i += b.size
    return ObservationBlock(
        names=tuple(x for b in blocks for x in b.names),
        units=tuple(x for b in blocks for x in b.units),
        kinds=tuple(x for b in blocks for x in b.kinds),
        values=np.concatenate([b.values for b in blocks]) if blocks else np.zeros(0),
        half_widths=np.concatenate([b.half_widths for b in blocks]) if blocks else np.zeros(0),
        covariance=cov,
        distributions=None,
        dof=np.concatenate([b.degrees_of_freedom for b in blocks]) if blocks else None,
    )


def sample_blocks(
    blocks: Sequence[ObservationBlock], rng: np.random.Generator, n: int
) -> FloatArray:
    """Sample each block with its own law and concatenate, shape ``(n, total size)``."""
    return np.concatenate([b.sample(rng, n) for b in blocks], axis=1)
