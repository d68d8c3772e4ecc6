"""Normal equations of a network in block-arrow form, solved and inverted by blocks.

Order the unknowns as the targets ``t`` (each a 3-vector that only its own observations
touch) and the small rest ``s`` (station parameters, the targets a scale bar joins, and
the Lagrange multipliers of a free network's inner constraints).  The normal matrix is

    M = [[D, B], [B^T, C]],   D = blockdiag(D_1 .. D_n) of 3x3 blocks,

and everything follows from the small Schur complement ``S = C - sum_i B_i^T D_i^-1 B_i``
(Schur; the selected inversion of a block-arrow matrix), with ``K_i = D_i^-1 B_i``:

    M^-1 = [[D^-1 + K S^-1 K^T, -K S^-1], [-S^-1 K^T, S^-1]]

so that a target's 3x3 covariance is ``D_i^-1 + K_i S^-1 K_i^T`` and its cross covariance
with the small unknowns ``-K_i S^-1``.  No matrix of the size of all unknowns is formed,
let alone inverted: 1,000 targets cost 1,000 3x3 inverses and one small dense one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.errors import InvalidInput


@dataclass(frozen=True)
class BlockArrow:
    """``M`` by its blocks: ``D`` (n, 3, 3), ``B`` (n, 3, m), ``C`` (m, m)."""

    D: FloatArray
    B: FloatArray
    C: FloatArray

    @property
    def n_small(self) -> int:
        return self.C.shape[0]


@dataclass(frozen=True)
class Factored:
    """``D_i^-1``, ``K_i = D_i^-1 B_i`` and ``S^-1``: what every solve and inverse reads."""

    D_inv: FloatArray
    K: FloatArray
    S_inv: FloatArray

    def solve(self, r_t: FloatArray, r_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``M^-1 (r_t, r_s)``: ``y = S^-1 (r_s - sum K_i^T r_t,i)``,
        ``x_i = D_i^-1 r_t,i - K_i y``."""
        y = self.S_inv @ (r_s - np.einsum("nim,ni->m", self.K, r_t))
        x = np.einsum("nij,nj->ni", self.D_inv, r_t) - self.K @ y
        return x, y

    def target_covariances(self) -> FloatArray:
        """Each target's 3x3 block of ``M^-1`` (n, 3, 3)."""
        ks = self.K @ self.S_inv
        return self.D_inv + np.einsum("nim,njm->nij", ks, self.K)

    def cross_covariances(self) -> FloatArray:
        """Each target's block of ``M^-1`` with the small unknowns (n, 3, m)."""
        return -(self.K @ self.S_inv)


def rank_defects(m: BlockArrow, rtol: float = 1e-10) -> tuple[list[int], FloatArray]:
    """Targets whose block ``D_i`` is singular, and a basis of the null space of the Schur
    complement (m, k): the directions the observations leave free once every target is
    fixed by its own.  Both are judged after Jacobi scaling, relative to ``rtol``."""
    d = m.D
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(m.B)) and np.all(np.isfinite(m.C))):
        raise InvalidInput(
            "observations",
            "the readings' derivatives are not finite: a station stands on a target it "
            "reads, or a coordinate is beyond what the instruments resolve",
        )
    scale = np.sqrt(np.maximum(np.einsum("nii->ni", d), 1e-300))
    ds = d / (scale[:, :, None] * scale[:, None, :])
    w = np.linalg.eigvalsh(ds)
    weak = [int(i) for i in np.flatnonzero(w[:, 0] <= rtol * np.maximum(w[:, -1], 1e-300))]
    if weak or m.n_small == 0:
        return weak, np.zeros((m.n_small, 0))
    _, s = schur(m, np.linalg.inv(d))
    # scaled by the small unknowns' own normal diagonal (before the targets are reduced
    # out): a direction the targets' elimination leaves nothing of is null even when every
    # direction is (one station alone, whose S is round-off only)
    cs = np.sqrt(np.maximum(np.diag(m.C), 1e-300))
    vals, vecs = np.linalg.eigh(s / np.outer(cs, cs))
    free = vals <= NULL_SHARE
    return [], vecs[:, free] / cs[:, None]


#: A direction of the Schur complement, scaled by the small unknowns' own normal diagonal,
#: is null below this (a determined one keeps a share of order one; round-off ~1e-12).
NULL_SHARE = 1e-8


def schur(m: BlockArrow, d_inv: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``K_i = D_i^-1 B_i`` and ``S = C - sum_i B_i^T K_i``."""
    k = d_inv @ m.B
    return k, m.C - np.einsum("nim,nik->mk", m.B, k)


def factor(m: BlockArrow) -> Factored:
    """Factor ``M`` by blocks (every ``D_i`` and ``S`` must be regular: see
    :func:`rank_defects`); :class:`InvalidInput` when they are not, numerically."""
    try:
        d_inv = np.linalg.inv(m.D)
        k, s = schur(m, d_inv)
        s_inv = np.linalg.inv(s) if s.size else np.zeros((0, 0))
    except np.linalg.LinAlgError as exc:
        raise InvalidInput("observations", "the normal equations are singular") from exc
    if not (np.all(np.isfinite(d_inv)) and np.all(np.isfinite(s_inv))):
        raise InvalidInput("observations", "the normal equations are singular")
    return Factored(d_inv, k, s_inv)
