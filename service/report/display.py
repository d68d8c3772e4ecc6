"""Numbers as a metrologist reads them: each value rounded to its uncertainty, the
uncertainty to two significant digits (GUM 7.2.6), angles in arc-seconds with degrees
beside and small lengths in micrometres; a value that rounds to nothing is 0 to the same
places ("0.0000"), not 1e-14.

The lab designer page (``static/app.js``, ``formatUncertainty``) follows the same rules;
the JSON answers keep full precision and their documented units.
"""

from __future__ import annotations

import math

#: Significant digits of a shown uncertainty (GUM 7.2.6: "at most two").
DIGITS = 2


def significant(u: float, digits: int = DIGITS) -> tuple[str, int]:
    """``u`` to ``digits`` significant digits, and the decimal places that leaves (negative
    for tens, hundreds...): ``0.0090457 -> ("0.0090", 4)``, ``1234 -> ("1200", -2)``."""
    if not (u > 0 and math.isfinite(u)):
        return "0", 0
    places = digits - 1 - math.floor(math.log10(u))
    r = round(u, places)
    if r >= 10.0 ** (digits - places):  # 0.0999 -> 0.10: one digit more than asked
        places -= 1
        r = round(u, places)
    return f"{r:.{max(places, 0)}f}", places


def rounded(value: float, places: int) -> str:
    """``value`` to ``places`` decimal places; one that rounds to zero is zero to those
    places (``"0.0000"``: no sign, no ``-0``, no ``1e-14``)."""
    if not math.isfinite(value):
        return str(value)
    r = round(value, places)
    if r == 0:
        r = 0.0
    return f"{r:.{max(places, 0)}f}"


def value_with_uncertainty(value: float, u: float) -> str:
    """The value to the last digit of its two-digit uncertainty: ``1724.77851, 0.0611 ->
    "1724.779"``; an angle of -2.5e-14 deg with u = 0.0025 deg -> ``"0.0000"``."""
    return rounded(value, significant(u)[1])


def uncertainty(u: float, unit: str) -> str:
    """An uncertainty in the unit a metrologist reads it in: an angle in arc-seconds with
    its degrees beside, a length under 1 mm in micrometres, anything else in its own
    unit."""
    if unit == "deg":
        return f"{significant(u * 3600.0)[0]} arcsec ({significant(u)[0]} deg)"
    if unit == "mm" and 0 < u < 1.0:
        return f"{significant(u * 1000.0)[0]} µm"
    return f"{significant(u)[0]} {unit}"
