"""A laser tracker (or total station) as the instrument that measures the tool point: the
pose design's measurement model when one station reads an SMR on the tool.

The station stands at a known pose in the frame the tool points are in (R_f: ``X, Y, Z,
omega, phi, kappa``, :mod:`optim.instruments.polar`) and reads the SMR's horizontal
direction, zenith angle and distance ``m = (Hz, V, D)``.  The point follows from one reading, so its
covariance at each pose is the readings' turned through the inverse of the polar
Jacobian, ``Sigma_P = J^-1 diag(sigma^2) J^-T`` with ``J = dm/dP``: the tracker's
transverse term ``u_t`` (grows with the distance) across the line of sight and its ADM's
along it.  That is what the pose design weights each pose with (instead of the theodolite
pair's triangulation), and a pose the station cannot see (range, elevation, an obstacle
between: :mod:`optim.networks.visibility`) is not a candidate.

It offers the theodolite pair's interface (:class:`~.measurement.TheodolitePair`):
``visibility``, ``covariances``, ``joint_covariance``, ``symbolic_covariance``,
``sight_rules``, ``simulate``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.identification.whitening import SharedCovariance
from caldoe.optim.instruments.polar import (
    PolarInstrument,
    polar_function,
    rotation,
)
from caldoe.optim.networks.visibility import Box, Sight, hidden_reasons

_KINDS = ("hz", "v", "d")


@dataclass(frozen=True)
class TrackerStation:
    """One polar instrument at a known pose in R_f (mm, rad)."""

    instrument: PolarInstrument
    pose: tuple[float, float, float, float, float, float]
    sight: Sight = Sight()
    boxes: tuple[Box, ...] = ()
    #: Where a refusal about it points in a request.
    field = "tracker.instrument"

    @cached_property
    def _polar(self) -> ca.Function:
        return polar_function()

    def readings(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(Hz, V, D)`` of each point (N, 3), ``dm/dP`` (N, 3, 3) and each reading's
        standard uncertainty (N, 3): rad, rad, mm."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        poses = np.tile(np.asarray(self.pose, dtype=float), (pts.shape[0], 1))
        m, _, jp_t = evaluate_rows(self._polar, poses, pts)
        jp = np.swapaxes(jp_t, 1, 2)  # evaluate_rows gives each matrix transposed
        std = np.stack([self.instrument.standard(k, m[:, 2], m[:, 1]) for k in _KINDS], axis=1)
        return m, jp, std

    def covariances(self, points: FloatArray) -> FloatArray:
        """Each point's covariance (N, 3, 3), mm^2: ``J^-1 diag(sigma^2) J^-T``."""
        m, jp, std = self.readings(points)
        near = m[:, 2] < 1e-6 * max(float(np.max(m[:, 2], initial=0.0)), 1.0)
        if near.any() or not np.all(np.isfinite(std)):
            raise InvalidInput(
                "tracker",
                f"a tool point at the tracker's own centre (pose {int(np.argmax(near))}) has no "
                "covariance: the station must stand away from the tool's reach",
            )
        inv = np.linalg.inv(jp)
        return np.einsum("nij,nj,nkj->nik", inv, std**2, inv)

    def shared_covariance(self, points: FloatArray) -> SharedCovariance:
        """All points' covariance: nothing shared (the station's pose is known)."""
        own = self.covariances(points)
        return SharedCovariance(own, np.zeros((3 * own.shape[0], 0)))

    def joint_covariance(self, points: FloatArray) -> FloatArray:
        """The (3N, 3N) covariance of all points: block-diagonal (the station's pose is
        known, so no error is shared between the points)."""
        return self.shared_covariance(points).dense()

    def visibility(self, points: FloatArray) -> FloatArray:
        """True where the station reads the point (range, elevation, no obstacle between)
        and the point is in no obstacle (here the obstacles are the lab's fixtures: a tool
        point inside one is a collision, not a reading; the robot carries the SMR and is no
        obstacle of its own)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        why = hidden_reasons(
            np.asarray(self.pose[:3], dtype=float), pts, [None] * len(pts), self.sight, self.boxes
        )
        seen = np.array([w is None for w in why], dtype=bool)
        for box in self.boxes:
            inside = np.all((pts >= np.asarray(box.lower)) & (pts <= np.asarray(box.upper)), axis=1)
            seen &= ~inside
        return seen

    def symbolic_covariance(self, p: ca.SX) -> ca.SX:
        """``Sigma_P`` as a CasADi expression of the point (for the Ipopt refinement)."""
        m, _, jp = self._polar(ca.DM(self.pose), p)
        jinv = ca.inv(jp)
        var = ca.vertcat(*(self.instrument.standard_expression(k, m[2], m[1]) ** 2 for k in _KINDS))
        return jinv @ ca.diag(var) @ jinv.T

    def sight_rules(self, p: ca.SX) -> list[ca.SX]:
        """The range and elevation rules of :meth:`visibility` as ``g >= 0`` (scaled; the
        obstacles are checked on the refined poses, as they are discrete)."""
        d = p - ca.DM(self.pose[:3])
        dist = ca.sqrt(ca.sumsqr(d))
        eps = 1e-6
        rules = [(dist - max(self.sight.min_range_mm, 1.0)) / 1000.0 - eps]
        if np.isfinite(self.sight.max_range_mm):
            rules.append((self.sight.max_range_mm - dist) / 1000.0 - eps)
        if self.sight.elevation_min_deg > -90.0:
            rules.append(d[2] / dist - np.sin(np.radians(self.sight.elevation_min_deg)) - eps)
        if self.sight.elevation_max_deg < 90.0:
            rules.append(np.sin(np.radians(self.sight.elevation_max_deg)) - d[2] / dist - eps)
        return rules

    def simulate(self, points: FloatArray, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` measured versions of all points (n, N, 3): each reading drawn normal with its
        standard uncertainty and turned back into a point exactly."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        m, _, std = self.readings(pts)
        draws = m[None] + rng.standard_normal((n, *m.shape)) * std[None]
        hz, v, dist = draws[..., 0], draws[..., 1], draws[..., 2]
        local = np.stack(
            [dist * np.sin(v) * np.cos(hz), -dist * np.sin(v) * np.sin(hz), dist * np.cos(v)],
            axis=-1,
        )
        r = np.asarray(ca.evalf(rotation(ca.SX(ca.DM(self.pose[3:6])))))
        return np.asarray(self.pose[:3]) + local @ r.T
