"""How the two theodolites measure tool positions: the ``point`` study, many points at once.

Each tool position ``P`` in R_f is triangulated from two azimuths and one elevation with the
baseline ``L, gamma1, gamma2`` carried in from a pre-calibration (thesis 4.3.1 eq. 4.3.1,
A.2), by the theodolite pair's model (:mod:`optim.instruments.theodolite_pair`).  Its error
covariance is

    Sigma_P = G_m Sigma_m G_m^T + G_b Sigma_b G_b^T

with ``G_m, G_b`` the sensitivities of the closed form to the readings and to the baseline.
Two positions share the baseline's error, so their errors are correlated:
``Cov(P_i, P_k) = G_b,i Sigma_b G_b,k^T``.  A position is *visible* when it lies in front of
the baseline, at least the minimum focusing distance from both theodolites, and seen at an
intersection angle within bounds.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import casadi as ca
import numpy as np

from caldoe.optim.chain import InputSource
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.identification.whitening import SharedCovariance
from caldoe.optim.instruments import Instrument
from caldoe.optim.instruments.theodolite_pair import OBSERVATIONS as PAIR_OBSERVATIONS
from caldoe.optim.instruments.theodolite_pair import pair_functions
from caldoe.optim.propagation.observations import (
    FloatArray,
    independent_readings,
    standard_from_resolution,
)


class PointInstrument(Protocol):
    """What the pose design and its report ask of the instrument measuring the tool point
    (the theodolite pair here, a tracker in :mod:`.tracker`)."""

    def visibility(self, points: FloatArray) -> FloatArray: ...
    def covariances(self, points: FloatArray) -> FloatArray: ...
    def joint_covariance(self, points: FloatArray) -> FloatArray: ...
    def shared_covariance(self, points: FloatArray) -> SharedCovariance: ...
    def symbolic_covariance(self, p: ca.SX) -> ca.SX: ...
    def sight_rules(self, p: ca.SX) -> list[ca.SX]: ...
    def simulate(self, points: FloatArray, rng: np.random.Generator, n: int) -> FloatArray: ...


@dataclass(frozen=True, eq=False)
class TheodolitePair:
    """The theodolites, their baseline (with covariance) and the lab's sight limits."""

    instrument: Instrument
    baseline: InputSource
    min_focus_distance_mm: float = 1400.0
    min_intersection_angle_deg: float = 10.0
    max_intersection_angle_deg: float = 170.0

    @cached_property
    def reading_std(self) -> FloatArray:
        """Standard uncertainties of (alpha, beta, phi), rad."""
        return np.array(
            [
                standard_from_resolution(
                    self.instrument.resolution(o), self.instrument.distribution
                )
                for o in PAIR_OBSERVATIONS
            ]
        )

    @cached_property
    def baseline_covariance(self) -> FloatArray:
        j = self.baseline.jacobian
        cov = np.zeros((j.shape[1], j.shape[1]))
        i = 0
        for blk in self.baseline.blocks:
            cov[i : i + blk.size, i : i + blk.size] = blk.covariance
            i += blk.size
        return j @ cov @ j.T

    def sensitivities(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Readings (N, 3), ``G_m`` (N, 3, 3) and ``G_b`` (N, 3, 3) at each point."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        n = pts.shape[0]
        b = np.tile(self.baseline.values, (n, 1))
        m0, jm, jb = evaluate_rows(pair_functions()["at_points"], pts, b)
        return m0, np.swapaxes(jm, 1, 2), np.swapaxes(jb, 1, 2)

    def covariances(self, points: FloatArray) -> FloatArray:
        """Each point's own error covariance (N, 3, 3), mm^2, the baseline's part included."""
        return self.shared_covariance(points).blocks()

    def shared_covariance(self, points: FloatArray) -> SharedCovariance:
        """The covariance of all points together as each point's own readings' part plus the
        shared baseline's, ``C = D + (G_b F)(G_b F)^T`` with ``F F^T`` the baseline's
        covariance (its eigen factor: it may be singular)."""
        _, gm, gb = self.sensitivities(points)
        n = gm.shape[0]
        own = np.einsum("nij,j,nkj->nik", gm, self.reading_std**2, gm)
        w, e = np.linalg.eigh(self.baseline_covariance)
        factor = e * np.sqrt(np.clip(w, 0.0, None))
        return SharedCovariance(own, gb.reshape(3 * n, -1) @ factor)

    def joint_covariance(self, points: FloatArray) -> FloatArray:
        """The (3N, 3N) covariance of all points together: the shared baseline correlates
        them."""
        return self.shared_covariance(points).dense()

    def visibility(self, points: FloatArray) -> FloatArray:
        """True where both theodolites can measure the point (see the module docstring)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        ell = float(self.baseline.values[0])
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        da = np.sqrt(x**2 + y**2 + z**2)
        db = np.sqrt((ell - x) ** 2 + y**2 + z**2)
        angle = np.degrees(np.pi - np.arctan2(y, x) - np.arctan2(y, ell - x))
        return (
            (y > 0)
            & (da >= self.min_focus_distance_mm)
            & (db >= self.min_focus_distance_mm)
            & (angle >= self.min_intersection_angle_deg)
            & (angle <= self.max_intersection_angle_deg)
        )

    def sight_rules(self, p: ca.SX) -> list[ca.SX]:
        """The rules of :meth:`visibility` as ``g >= 0`` (scaled), for the refinement."""
        x, y, z = p[0], p[1], p[2]
        ell = float(self.baseline.values[0])
        f = self.min_focus_distance_mm
        angle = ca.pi - ca.atan2(y, x) - ca.atan2(y, ell - x)
        lo = np.radians(self.min_intersection_angle_deg)
        hi = np.radians(self.max_intersection_angle_deg)
        eps = 1e-6  # keep Ipopt's iterates strictly inside (it may end on a bound to 1e-8)
        return [
            y / 1000.0 - eps,
            (ca.sqrt(x**2 + y**2 + z**2) - f) / 1000.0 - eps,
            (ca.sqrt((ell - x) ** 2 + y**2 + z**2) - f) / 1000.0 - eps,
            angle - lo - eps,
            hi - angle - eps,
        ]

    def symbolic_covariance(self, p: ca.SX) -> ca.SX:
        """``Sigma_P`` as a CasADi expression of the point (for the Ipopt refinement)."""
        pair = pair_functions()
        b = ca.DM(self.baseline.values)
        m0 = pair["readings"](p, b)
        gm, gb = pair["jacobian"](m0, b)
        return (
            gm @ ca.diag(ca.DM(self.reading_std**2)) @ gm.T
            + gb @ ca.DM(self.baseline_covariance) @ gb.T
        )

    def simulate(self, points: FloatArray, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` measured versions of all points (n, N, 3): the readings drawn with the
        instrument's law, one baseline drawn per version (shared by its points), and the
        real closed form applied."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        m0, _, _ = self.sensitivities(pts)
        src = np.concatenate([blk.sample(rng, n) for blk in self.baseline.blocks], axis=1)
        base = self.baseline.estimator(src)  # (n, 3)
        own = PAIR_OBSERVATIONS
        half = np.array([self.instrument.resolution(o) for o in own])
        block = independent_readings(
            [o.name for o in own] * pts.shape[0],
            [o.unit for o in own] * pts.shape[0],
            [o.kind for o in own] * pts.shape[0],
            m0.ravel(),
            np.tile(half, pts.shape[0]),
            [self.instrument.distribution] * (3 * pts.shape[0]),
        )
        readings = block.sample(rng, n).reshape(n * pts.shape[0], 3)
        b = np.repeat(base, pts.shape[0], axis=0)
        (est,) = evaluate_rows(pair_functions()["triangulate"], readings, b)
        return est.reshape(n, pts.shape[0], 3)
