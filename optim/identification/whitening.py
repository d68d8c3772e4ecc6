"""Whitening the measured tool points: a ``W`` with ``W C W^T = I`` for their covariance ``C``.

The weighted least squares of :mod:`.identify` needs ``W`` only through products ``W x``
(the whitened residual and Jacobian), and any ``W`` with ``W^T W = C^-1`` gives the same
steps, chi-square and singular values.  Three forms of ``C``:

- per pose, ``(N, 3, 3)``: ``W = L^-1`` is block diagonal (one 3x3 Cholesky factor per
  pose, inverted in a batch) and kept sparse;
- the points of a theodolite pair together, :class:`SharedCovariance`: each point's own
  readings plus the shared baseline's error, ``C = D + U U^T`` with ``D`` block diagonal
  and ``U`` of a few columns (one per baseline error).  With ``V = L_D^-1 U = Q S R^T``
  (thin SVD), ``C = L_D (I + Q S^2 Q^T) L_D^T`` and

      ``W = (I + Q diag((1 + s^2)^-1/2 - 1) Q^T) L_D^-1``,

  so ``W C W^T = I`` and ``W x`` costs O(N): the dense 3N x 3N factor it replaces cost
  O(N^3) (2,000 poses: 20 s, past any request's limit before the first deadline check);
- a dense ``(3N, 3N)`` matrix: ``L^-1`` of its Cholesky factor, dense.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray


@dataclass(frozen=True)
class SharedCovariance:
    """``C = blockdiag(own) + shared shared^T``: ``own`` (N, 3, 3) each point's own error
    covariance (mm^2), ``shared`` (3N, r) the factor of the error every point shares."""

    own: FloatArray
    shared: FloatArray

    def blocks(self) -> FloatArray:
        """Each point's own covariance (N, 3, 3) with its diagonal block of the shared part:
        the diagonal blocks of :meth:`dense`."""
        n = self.own.shape[0]
        u = self.shared.reshape(n, 3, -1)
        return self.own + u @ np.swapaxes(u, 1, 2)

    def dense(self) -> FloatArray:
        """The (3N, 3N) matrix."""
        return scipy.linalg.block_diag(*self.own) + self.shared @ self.shared.T


@dataclass(frozen=True)
class Whitener:
    """``W = (I + Q diag(c) Q^T) B`` with ``B`` sparse block diagonal (see the module)."""

    blocks: scipy.sparse.csr_array
    q: FloatArray  # (3N, r) orthonormal columns
    c: FloatArray  # (r,)

    def __matmul__(self, x: FloatArray) -> FloatArray:
        y = np.asarray(self.blocks @ x)
        if self.c.size:
            qty = self.q.T @ y
            y = y + self.q @ (qty * self.c.reshape(-1, *([1] * (y.ndim - 1))))
        return y

    def toarray(self) -> FloatArray:
        """``W`` as a dense matrix (for checks)."""
        return self @ np.eye(self.blocks.shape[0])


def whitener(covariance: FloatArray | SharedCovariance, n_poses: int) -> Whitener | FloatArray:
    """A ``W`` with ``W C W^T = I`` for the measurement covariance ``C``, given per pose
    (N, 3, 3), as a :class:`SharedCovariance`, or for all poses together (3N, 3N)."""
    if isinstance(covariance, SharedCovariance):
        blocks = _block_inverse_factor(covariance.own, n_poses)
        v = np.asarray(blocks @ covariance.shared)
        q, s, _ = np.linalg.svd(v, full_matrices=False)
        return Whitener(blocks, q, 1.0 / np.sqrt(1.0 + s**2) - 1.0)
    cov = np.asarray(covariance, dtype=float)
    if cov.shape == (n_poses, 3, 3):
        return Whitener(
            _block_inverse_factor(cov, n_poses), np.zeros((3 * n_poses, 0)), np.zeros(0)
        )
    if cov.shape != (3 * n_poses, 3 * n_poses):
        raise ValueError(f"covariance must be ({n_poses}, 3, 3) or ({3 * n_poses}, {3 * n_poses})")
    chol = _cholesky(0.5 * (cov + cov.T))
    return scipy.linalg.solve_triangular(chol, np.eye(3 * n_poses), lower=True)


def _block_inverse_factor(own: FloatArray, n_poses: int) -> scipy.sparse.csr_array:
    """``L^-1`` of each pose's 3x3 Cholesky factor, as one sparse block-diagonal matrix."""
    own = np.asarray(own, dtype=float)
    if own.shape != (n_poses, 3, 3):
        raise ValueError(f"each pose's covariance must be ({n_poses}, 3, 3)")
    inv = np.tril(np.linalg.inv(_cholesky(0.5 * (own + np.swapaxes(own, 1, 2)))))
    pose, row, col = np.nonzero(np.tril(np.ones((n_poses, 3, 3), dtype=bool)))
    return scipy.sparse.csr_array(
        (inv[pose, row, col], (3 * pose + row, 3 * pose + col)), shape=(3 * n_poses, 3 * n_poses)
    )


def _cholesky(cov: FloatArray) -> FloatArray:
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as exc:
        raise InvalidInput(
            "measured",
            "the measured points' covariance is not positive definite: some points lie so "
            "near the line through A and B, or so close together, that they add no "
            "independent measurement",
        ) from exc
