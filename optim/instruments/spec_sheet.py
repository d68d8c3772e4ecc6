"""Spec-sheet accuracies as standard uncertainties (ISO 10360-10, ASME B89.4.19, GUM 4.3).

A manufacturer states a term as a maximum permissible error ``MPE(L) = a + b L`` (a laser
tracker's transverse and ADM terms) or as a standard deviation ``a + b ppm`` (a total
station's distance).  How an MPE becomes a standard uncertainty ``u`` is a choice the user
states, one of :data:`MPE_READINGS`:

* ``"mpe_95"``: the MPE is a 95 % bound of a normal error, ``u = MPE / z`` with the
  normal quantile ``z = Phi^-1(0.975) = 1.959964`` (not the rounded 1.96);
* ``"typical_half"``: the manufacturer's "typical results are half the MPE" taken as the
  standard uncertainty, ``u = MPE / 2`` (Leica's AT960/AT500 manuals);
* ``"rectangular"``: the MPE bounds a uniform error, ``u = MPE / sqrt(3)`` (GUM 4.3.7).

A tracker's transverse term is a length perpendicular to the line of sight: its angular
standard uncertainty at range ``D`` is ``u_t / D`` (rad) for the zenith angle and
``u_t / (D sin V)`` for the horizontal direction, whose arc lies in the horizontal plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from caldoe.optim.errors import InvalidInput

#: How an MPE is read as a standard uncertainty: ``u = MPE * factor``.
MPE_READINGS = {
    "mpe_95": 1.0 / 1.959963984540054,
    "typical_half": 0.5,
    "rectangular": 1.0 / math.sqrt(3.0),
}


@dataclass(frozen=True)
class LengthTerm:
    """``a + b L``: ``a`` in mm and ``b`` in mm per m of range (``b = ppm / 1000``)."""

    a_mm: float
    b_mm_per_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("a_mm", "b_mm_per_m"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise InvalidInput(name, "must be a finite number >= 0")

    def at(self, range_mm: float) -> float:
        """The term's value at ``range_mm``, mm."""
        return self.a_mm + self.b_mm_per_m * range_mm / 1000.0


def standard_from_mpe(mpe_mm: float, reading: str) -> float:
    """The standard uncertainty of an error whose MPE is ``mpe_mm``, read as ``reading``."""
    if reading not in MPE_READINGS:
        raise InvalidInput("mpe_reading", f"must be one of {sorted(MPE_READINGS)}")
    return mpe_mm * MPE_READINGS[reading]
