"""Polar instruments: theodolites, total stations and laser trackers.

Each observes a target from its station as a horizontal direction ``Hz``, a zenith angle
``V`` and (total station, tracker) a slope distance ``D``.  In the station's frame, with
``d = R^T (P - S)`` the target seen from the station::

    Hz = atan2(-d_y, d_x)            clockwise from the circle's zero, seen from above
    V  = atan2(sqrt(d_x^2 + d_y^2), d_z)    from the station's vertical axis (zenith)
    D  = |d|

``R = R_z(kappa) R_y(phi) R_x(omega)`` is the station's orientation: a levelled station
(a theodolite's or total station's compensator, a tracker's inclination sensor) has
``omega = phi = 0`` and only the azimuth ``kappa`` of its circle's zero unknown; a free
station has all three.

How well each is observed (:class:`PolarInstrument`):

* the angles as a resolution read by a distribution, the theodolite's semantics of the
  thesis studies (``rectangular``: the resolution bounds the error, ``u = Delta/sqrt 3``;
  ``quantization``; ``normal``: the number is the standard deviation), or, for a tracker,
  as a transverse length term ``a + b L`` (an MPE, :mod:`.spec_sheet`): ``u_V = u_t / D``,
  ``u_Hz = u_t / (D sin V)``;
* the distance as ``a + b L``: a standard deviation (a total station's ``a mm + b ppm``)
  or an MPE read as the user states (a tracker's ADM or interferometer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from caldoe.optim.arrays import FloatArray
from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments.spec_sheet import MPE_READINGS, LengthTerm, standard_from_mpe
from caldoe.optim.propagation.observations import (
    DISTRIBUTIONS,
    bound_from_resolution,
    standard_from_resolution,
)
from caldoe.optim.units import to_internal

#: The kinds of polar instrument and what each observes.
POLAR_KINDS = {
    "theodolite": ("hz", "v"),
    "total_station": ("hz", "v", "d"),
    "laser_tracker": ("hz", "v", "d"),
}
#: A distance read as a standard deviation (``"standard"``) or as an MPE.
DISTANCE_READINGS = ("standard", *MPE_READINGS)
#: The instrument's own parameters a network may estimate (self-characterisation): the
#: distance meter's additive constant ``c`` (mm) and scale ``s`` (ppm),
#: ``D_read = D (1 + s 10^-6) + c``.
CALIBRATABLE = ("additive_constant", "scale")


@dataclass(frozen=True)
class PolarInstrument:
    """One instrument's accuracy (API units: arc-seconds, mm, mm per m).

    Attributes
    ----------
    kind : str
        ``theodolite``, ``total_station`` or ``laser_tracker`` (:data:`POLAR_KINDS`).
    hz_arcsec, v_arcsec : float
        The horizontal and vertical circles' resolution (or standard deviation, with
        ``distribution="normal"``), arc-seconds.
    distribution : str
        How the angle resolutions are read (the thesis studies' semantics).
    transverse : LengthTerm, optional
        A tracker's transverse MPE ``a + b L`` (mm, mm/m); replaces the angle resolutions.
    distance : LengthTerm, optional
        ``a + b L`` of the distance (mm, mm/m: 1 ppm = 0.001 mm/m).
    distance_reading : str
        ``standard`` (the term is a standard deviation) or an MPE reading.
    mpe_reading : str
        How the transverse MPE is read (:data:`~.spec_sheet.MPE_READINGS`).
    calibrate : tuple of str
        Parameters of this instrument the network estimates (:data:`CALIBRATABLE`).
    """

    kind: str = "theodolite"
    hz_arcsec: float = 3.0
    v_arcsec: float = 3.0
    distribution: str = "rectangular"
    transverse: LengthTerm | None = None
    distance: LengthTerm | None = None
    distance_reading: str = "standard"
    mpe_reading: str = "mpe_95"
    calibrate: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in self.calibrate:
            if name not in CALIBRATABLE:
                raise InvalidInput("calibrate", f"must be among {list(CALIBRATABLE)}")
        if self.calibrate and self.kind == "theodolite":
            raise InvalidInput("calibrate", "a theodolite measures no distance to calibrate")
        if self.kind not in POLAR_KINDS:
            raise InvalidInput("kind", f"must be one of {sorted(POLAR_KINDS)}")
        for name in ("hz_arcsec", "v_arcsec"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise InvalidInput(name, "must be a finite number > 0")
        if self.distribution not in DISTRIBUTIONS:
            raise InvalidInput("distribution", f"must be one of {list(DISTRIBUTIONS)}")
        if self.distance_reading not in DISTANCE_READINGS:
            raise InvalidInput("distance_reading", f"must be one of {list(DISTANCE_READINGS)}")
        if self.mpe_reading not in MPE_READINGS:
            raise InvalidInput("mpe_reading", f"must be one of {sorted(MPE_READINGS)}")
        if "d" in self.observes and self.distance is None:
            raise InvalidInput("distance", f"a {self.kind} measures distances: give their accuracy")
        if self.transverse is not None and self.transverse.at(1000.0) <= 0:
            raise InvalidInput("transverse", "must be positive")
        if self.distance is not None and self.distance.at(1000.0) <= 0:
            raise InvalidInput("distance", "must be positive")

    @property
    def observes(self) -> tuple[str, ...]:
        return POLAR_KINDS[self.kind]

    def standard(self, kind: str, range_mm: FloatArray, zenith_rad: FloatArray) -> FloatArray:
        """Standard uncertainties of observations of ``kind`` (``hz``, ``v``, ``d``) at the
        given ranges and zenith angles: rad for the angles, mm for distances."""
        rng = np.asarray(range_mm, dtype=float)
        u = self._by_range(kind, rng, np.asarray(zenith_rad), np.sin, np.abs, np.maximum)
        return np.full(rng.shape, self._resolution_standard(kind)) if u is None else u

    def standard_expression(self, kind: str, range_mm: ca.SX, zenith_rad: ca.SX) -> ca.SX:
        """:meth:`standard` as a CasADi expression of the range and zenith angle (what a
        network design differentiates): the same terms."""
        u = self._by_range(kind, range_mm, zenith_rad, ca.sin, ca.fabs, ca.fmax)
        return ca.SX(self._resolution_standard(kind)) if u is None else u

    def _by_range(self, kind: str, rng: Any, zen: Any, sin: Any, fabs: Any, fmax: Any) -> Any:
        """The range-dependent standard uncertainty (``None`` for an angle read as a
        resolution), with the array functions ``sin``, ``fabs``, ``fmax`` of numpy or
        CasADi: the distance ``a + b L``, a tracker's transverse ``u_t / D`` (V) and
        ``u_t / (D |sin V|)`` (Hz, ``|sin V|`` kept off zero)."""
        if kind == "d":
            assert self.distance is not None
            term = self.distance.a_mm + self.distance.b_mm_per_m * rng / 1000.0
            if self.distance_reading == "standard":
                return term
            return standard_from_mpe(1.0, self.distance_reading) * term
        if self.transverse is None:
            return None
        t = self.transverse.a_mm + self.transverse.b_mm_per_m * rng / 1000.0
        u = standard_from_mpe(1.0, self.mpe_reading) * t / rng
        return u / fmax(fabs(sin(zen)), 1e-9) if kind == "hz" else u

    def _resolution_standard(self, kind: str) -> float:
        arcsec = self.hz_arcsec if kind == "hz" else self.v_arcsec
        return standard_from_resolution(arcsec * to_internal("arcsec"), self.distribution)

    def bound(self, kind: str, range_mm: FloatArray, zenith_rad: FloatArray) -> FloatArray:
        """The bound of each error that a worst case sums: the resolution's bound for angles
        read as resolutions, 3 standard deviations for normal and MPE-derived terms."""
        if kind != "d" and self.transverse is None:
            arcsec = self.hz_arcsec if kind == "hz" else self.v_arcsec
            b0 = bound_from_resolution(arcsec * to_internal("arcsec"), self.distribution)
            return np.full(np.shape(range_mm), b0)
        return 3.0 * self.standard(kind, range_mm, zenith_rad)


def _turn(angle: ca.SX, i: int, j: int, sign: float) -> ca.SX:
    """The rotation by ``angle`` in the plane of axes ``i, j`` (``sign`` -1 for R_y)."""
    r = ca.SX.eye(3)
    c, s = ca.cos(angle), ca.sin(angle)
    r[i, i], r[j, j] = c, c
    r[i, j], r[j, i] = -sign * s, sign * s
    return r


def rotation(angles: ca.SX) -> ca.SX:
    """``R = R_z(kappa) R_y(phi) R_x(omega)`` of ``(omega, phi, kappa)``: station to lab."""
    return _turn(angles[2], 0, 1, 1.0) @ _turn(angles[1], 0, 2, -1.0) @ _turn(angles[0], 1, 2, 1.0)


def polar_readings(station: ca.SX, target: ca.SX) -> ca.SX:
    """``(Hz, V, D)`` of ``target`` (lab frame) from ``station = (X, Y, Z, omega, phi,
    kappa)`` (the module docstring's equations)."""
    d = rotation(station[3:6]).T @ (target - station[0:3])
    horizontal = ca.sqrt(d[0] ** 2 + d[1] ** 2)
    return ca.vertcat(ca.atan2(-d[1], d[0]), ca.atan2(horizontal, d[2]), ca.sqrt(ca.sumsqr(d)))


def polar_function() -> ca.Function:
    """``(station (6), target (3)) -> (m (3), dm/dstation (3x6), dm/dtarget (3x3))`` by AD."""
    s, p = ca.SX.sym("s", 6), ca.SX.sym("p", 3)
    m = polar_readings(s, p)
    return ca.Function(
        "polar", [s, p], [m, ca.densify(ca.jacobian(m, s)), ca.densify(ca.jacobian(m, p))]
    )


def at960(reading: str = "typical_half") -> PolarInstrument:
    """A Leica AT960/AT500-like laser tracker from its spec sheet (ISO 10360-10): transverse
    MPE 15 um + 6 um/m, ADM 10 um + 0.3 um/m, both read as ``reading``."""
    return PolarInstrument(
        "laser_tracker",
        transverse=LengthTerm(0.015, 0.006),
        distance=LengthTerm(0.010, 0.0003),
        mpe_reading=reading,
        distance_reading=reading,
    )
