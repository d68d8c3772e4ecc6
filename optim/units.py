"""Units at the core's edge.

Inside CasADi expressions every length is in mm and every angle in radians.  Users speak
mm, degrees and (for instrument resolutions) arc-seconds; these factors convert a value in
the named unit to the internal unit.
"""

from __future__ import annotations

import math

from caldoe.optim.errors import InvalidInput

_TO_INTERNAL = {
    "mm": 1.0,
    "deg": math.pi / 180.0,
    "arcsec": math.pi / 648000.0,
    "rad": 1.0,
    "1": 1.0,
    "N": 1.0,
    "N*mm/rad": 1.0,
    "N*m/deg": 1000.0 * 180.0 / math.pi,
    "N*m^2": 1e6,  # flexural rigidity E I, internally N*mm^2
}

#: Units in which the design objective measures an error of a quantity of the given unit:
#: lengths in mm, angles in arc-seconds (so a weight of 1 makes 1 mm count like 1").
OBJECTIVE_UNIT = {"mm": "mm", "deg": "arcsec", "rad": "arcsec", "1": "1"}


def to_internal(unit: str) -> float:
    """Factor that converts a value in ``unit`` to the internal unit (mm or rad)."""
    try:
        return _TO_INTERNAL[unit]
    except KeyError as exc:
        raise InvalidInput("unit", f"unknown unit {unit!r}") from exc


def objective_factor(unit: str) -> float:
    """Factor that converts an internal error of a quantity in ``unit`` to objective units."""
    target = OBJECTIVE_UNIT.get(unit, unit)
    return 1.0 / to_internal(target)
