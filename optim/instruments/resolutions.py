"""The instruments of a study: resolutions and how they are read.

Resolutions ``Delta`` are read by ``distribution``: it gives each its standard uncertainty
and the bound of its error, which the thesis's worst-case measure sums (see
:func:`optim.propagation.observations.standard_from_resolution` and
:func:`~optim.propagation.observations.bound_from_resolution`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.observations import DISTRIBUTIONS
from caldoe.optim.units import to_internal


@dataclass(frozen=True)
class ObservationSpec:
    """A primitive observation: an instrument reading or a reference length.

    ``kind`` is one of :data:`READING_KINDS` (``"azimuth"``, ``"elevation"``,
    ``"length"``, ...); for lengths ``reference`` names the reference length whose
    accuracy applies (``"R"``, ``"r1"``, ...).  The instrument that makes the reading
    gives its resolution (:meth:`Instrument.resolution`).
    """

    name: str
    unit: str
    kind: str
    description: str
    reference: str | None = None


#: The kinds of reading an instrument makes (each with its resolution).
READING_KINDS = ("azimuth", "elevation", "length", "encoder", "load", "lever", "deflection")


@dataclass(frozen=True)
class Instrument:
    """Theodolite and reference-length accuracies (API units).

    Attributes
    ----------
    azimuth_arcsec, elevation_arcsec : float
        Horizontal and vertical circle resolutions of the theodolites, arc-seconds.
    length_mm : float or mapping
        Accuracy of the reference lengths, mm: one number for all, or one per reference
        length (``{"R": 0.1, "r1": 0.05}``).
    distribution : str
        How a resolution is read: ``rectangular``, ``quantization`` or ``normal``.
    encoder_arcsec : float
        Resolution of the robot's joint encoders, arc-seconds (a PUMA 560 count is about
        0.006 deg = 21.6"); it applies to joint positions read from the robot.
    load_N, lever_mm : float
        Accuracy of a calibrated load (newtons) and of a distance from the joint centre
        (mm: the joint centre's error; a load's lever, a dial gauge's place), for the
        joint-stiffness and link-compliance studies.
    dial_gauge_mm : float
        Resolution of the dial gauges that read a link's deflection (mm), for the
        link-compliance study.
    degrees_of_freedom : mapping
        Degrees of freedom ``nu`` of the standard uncertainty of each kind of reading
        (``azimuth``, ``elevation``, ``length``, ``encoder``, ``load``, ``lever``,
        ``deflection``); a kind
        left out is type B with ``nu`` infinite.  A type-A uncertainty from the mean of
        ``n`` repeated readings has ``nu = n - 1`` (GUM G.3).  The estimates' effective
        degrees of freedom follow by Welch-Satterthwaite (GUM G.4).
    """

    azimuth_arcsec: float = 3.0
    elevation_arcsec: float = 3.0
    length_mm: float | Mapping[str, float] = 0.1
    distribution: str = "rectangular"
    encoder_arcsec: float = 21.6
    load_N: float = 0.5
    lever_mm: float = 0.5
    dial_gauge_mm: float = 0.01
    degrees_of_freedom: Mapping[str, float] = field(default_factory=dict)
    _lengths: tuple[tuple[str, float], ...] = field(default=(), init=False, repr=False)

    def __post_init__(self) -> None:
        for name in (
            "azimuth_arcsec",
            "elevation_arcsec",
            "encoder_arcsec",
            "load_N",
            "lever_mm",
            "dial_gauge_mm",
        ):
            _check_resolution(f"instrument.{name}", getattr(self, name))
        if isinstance(self.length_mm, Mapping):
            for key, value in self.length_mm.items():
                _check_resolution(f"instrument.length_accuracy_mm.{key}", value)
            object.__setattr__(self, "_lengths", tuple(sorted(self.length_mm.items())))
        else:
            _check_resolution("instrument.length_accuracy_mm", self.length_mm)
        if self.distribution not in DISTRIBUTIONS:
            raise InvalidInput("instrument.distribution", f"must be one of {list(DISTRIBUTIONS)}")
        for kind, nu in dict(self.degrees_of_freedom).items():
            where = f"instrument.degrees_of_freedom.{kind}"
            if kind not in READING_KINDS:
                raise InvalidInput(where, f"unknown kind of reading; one of {list(READING_KINDS)}")
            if not isinstance(nu, int | float) or not math.isfinite(nu) or nu < 1:
                raise InvalidInput(where, "must be a finite number >= 1 (leave it out for type B)")

    @property
    def named_lengths(self) -> frozenset[str]:
        """Reference lengths given their own accuracy."""
        return frozenset(k for k, _ in self._lengths)

    def resolution(self, spec: ObservationSpec) -> float:
        """Worst-case bound ``Delta`` of an observation, internal units (rad or mm)."""
        if spec.kind == "azimuth":
            return self.azimuth_arcsec * to_internal("arcsec")
        if spec.kind == "elevation":
            return self.elevation_arcsec * to_internal("arcsec")
        if spec.kind == "encoder":
            return self.encoder_arcsec * to_internal("arcsec")
        if spec.kind == "load":
            return float(self.load_N)
        if spec.kind == "lever":
            return float(self.lever_mm)
        if spec.kind == "deflection":
            return float(self.dial_gauge_mm)
        if spec.kind == "length":
            if not isinstance(self.length_mm, Mapping):
                return float(self.length_mm)
            lengths = dict(self._lengths)
            if spec.reference not in lengths:
                raise InvalidInput(
                    f"instrument.length_accuracy_mm.{spec.reference}",
                    f"the accuracy of reference length {spec.reference} is required",
                )
            return float(lengths[spec.reference])
        raise InvalidInput("instrument", f"no resolution for observations of kind {spec.kind!r}")

    def dof(self, spec: ObservationSpec) -> float:
        """Degrees of freedom of an observation's standard uncertainty (inf: type B)."""
        return float(dict(self.degrees_of_freedom).get(spec.kind, math.inf))

    def resolution_unit(self, spec: ObservationSpec) -> str:
        return "arcsec" if spec.kind in ("azimuth", "elevation", "encoder") else spec.unit


def _check_resolution(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise InvalidInput(name, "must be a finite number")
    if value < 0:
        raise InvalidInput(name, "must not be negative")
    if value > (3600.0 if name.endswith("arcsec") else 1000.0):
        raise InvalidInput(
            name, "is beyond a first-order analysis (at most 3600 arc-seconds or 1000 mm)"
        )
