"""Positioning accuracy of a robot's hand from its joints' errors (seed 002).

The hand's error covariance ``A diag(sigma^2) A^T`` (seed 002 eqs. 5 and 23, with ``A`` the
position Jacobian), the ellipse/ellipsoid of probability concentration (2.1, 3.1), the
polygon/polyhedron estimate (2.2, 3.2) and a Monte Carlo check that moves the real forward
kinematics with normal joint errors.  Works for any number of joints; planar arms (whose
hand never leaves a plane) get an ellipse in that plane.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from caldoe.optim import budget
from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import FloatArray
from caldoe.optim.propagation.regions import Ellipsoid, confidence_ellipsoid, zonotope_ellipsoid
from caldoe.optim.robot import Robot

_MC_CHUNK = 20_000  # draws per batch of the Monte Carlo


@dataclass(frozen=True)
class AccuracyMonteCarlo:
    samples: int
    seed: int
    mean_offset: FloatArray  # (d,), mm: the non-linear bias of the hand
    covariance: FloatArray  # (d, d), mm^2
    std_ratio: FloatArray  # (d,) along the principal axes, Monte Carlo over first order
    coverage: float  # fraction of draws inside the first-order ellipsoid


@dataclass(frozen=True)
class Accuracy:
    """The hand's positioning accuracy at one pose (mm)."""

    position: FloatArray  # (3,) nominal hand position
    jacobian: FloatArray  # (3, n)
    covariance: FloatArray  # (d, d), in the plane/space of motion
    plane: FloatArray  # (d, 3): rows span the space the hand moves in (identity for d = 3)
    ellipsoid: Ellipsoid
    zonotope: Ellipsoid
    monte_carlo: AccuracyMonteCarlo | None


def positioning_accuracy(
    robot: Robot,
    joints: Sequence[float],
    joint_std: Sequence[float],
    probability: float,
    *,
    chi2_quantile: float | None = None,
    kappa: float | None = None,
    monte_carlo: tuple[int, int] | None = None,
) -> Accuracy:
    """Seed 002's two methods and a Monte Carlo check at joint values ``joints`` (rad/mm).

    ``joint_std`` are the joints' standard deviations (rad or mm).  ``chi2_quantile`` and
    ``kappa`` override ``chi2_p(d)`` and ``sqrt(3) p^(1/d)`` (the paper's rounded 2.26,
    3.5, 1.43 and 1.525); by default the exact values are used and reported.
    """
    q = robot._q(joints)
    sigma = np.asarray(joint_std, dtype=float).ravel()
    if sigma.size != robot.dof:
        raise InvalidInput("joint_std", f"needs {robot.dof} standard deviations, got {sigma.size}")
    if not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
        raise InvalidInput("joint_std", "must be finite and not negative")
    jac = robot.jacobian(q)
    pos = robot.fk(q)[:3, 3]
    plane = _motion_space(jac)
    a = plane @ jac  # (d, n) in the coordinates of the space of motion
    cov_q = np.diag(sigma**2)
    cov = a @ cov_q @ a.T
    ell = confidence_ellipsoid(cov, probability, chi2_quantile)
    zon = zonotope_ellipsoid(a, cov_q, probability, kappa)
    mc = None
    if monte_carlo is not None:
        mc = _monte_carlo(robot, q, sigma, plane, pos, cov, ell, *monte_carlo)
    return Accuracy(pos, jac, cov, plane, ell, zon, mc)


def _motion_space(jac: FloatArray) -> FloatArray:
    """Rows spanning the directions the hand can move in (3 unless the arm is planar)."""
    u, sv, _ = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-9 * max(sv[0], 1e-300)))
    if rank == 3 or rank == 0:
        return np.eye(3)
    basis = u[:, :rank].T
    # a planar arm: express it in the world axes of that plane when they are ones
    aligned = [e for e in np.eye(3) if np.linalg.norm(basis @ e) > 1 - 1e-9]
    return np.array(aligned) if len(aligned) == rank else basis


def _monte_carlo(
    robot: Robot,
    q: FloatArray,
    sigma: FloatArray,
    plane: FloatArray,
    pos: FloatArray,
    cov: FloatArray,
    ell: Ellipsoid,
    samples: int,
    seed: int,
) -> AccuracyMonteCarlo:
    if not 100 <= samples <= 2_000_000:
        raise InvalidInput("monte_carlo.samples", "must be between 100 and 2000000")
    budget.admit(
        "monte_carlo.samples",
        float(samples) * q.size,
        f"{samples} draws of the forward kinematics of {q.size} joints",
    )
    rng = np.random.default_rng(seed)
    inv = np.linalg.pinv(cov)
    k = plane.shape[0]
    total, outer, inside_count, n = np.zeros(k), np.zeros((k, k)), 0, 0
    # in chunks: memory stays flat in ``samples``, and the deadline is checked between them
    for start in range(0, samples, _MC_CHUNK):
        if start:
            budget.check("the positioning-accuracy Monte Carlo", "monte_carlo.samples")
        m = min(_MC_CHUNK, samples - start)
        draws = q + rng.standard_normal((m, q.size)) * sigma
        dev = (robot.fk_many(draws) - pos) @ plane.T
        total += dev.sum(axis=0)
        outer += dev.T @ dev
        inside_count += int(
            np.sum(np.einsum("ni,ij,nj->n", dev, inv, dev) <= (ell.quantile or 0.0))
        )
        n += m
    mean = total / n
    emp = np.atleast_2d((outer - n * np.outer(mean, mean)) / (n - 1))
    axes = ell.axes
    first = np.einsum("ij,jk,ik->i", axes, cov, axes)
    second = np.einsum("ij,jk,ik->i", axes, emp, axes)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.sqrt(np.where(first > 0, second / first, np.nan))
    inside = inside_count / n
    return AccuracyMonteCarlo(samples, seed, mean, emp, ratio, inside)
