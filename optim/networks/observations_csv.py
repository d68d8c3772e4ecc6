"""Measured polar observations from a CSV file, as trackers and total stations export them.

One row per pointing: ``station, target, face`` and any of the readings, each column named
with its unit: ``hz_deg`` / ``hz_gon`` / ``hz_rad``, ``v_deg`` / ``v_gon`` / ``v_rad``
(zenith angle), ``d_mm`` / ``d_m`` (slope distance).  ``face`` is 1 or 2 (face left / face
right, "I" and "II" also read).  A face-2 reading is first turned into its face-1
equivalent, ``Hz - 180 deg`` and ``360 deg - V``; then the two faces of a pointing are

* ``combine``: averaged into one observation each (their standard deviation divided by
  sqrt 2, the mean of two independent readings), or
* ``separate``: kept as two observations.

Lines starting with ``#`` are comments (the instrument, the date, the operator).
"""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.model import Observation

FIELD = "observations_csv"
_ANGLE_UNITS = {"deg": math.pi / 180.0, "gon": math.pi / 200.0, "rad": 1.0}
_LENGTH_UNITS = {"mm": 1.0, "m": 1000.0}
_FACES = {"1": 1, "2": 2, "i": 1, "ii": 2}


def _columns(header: list[str]) -> dict[str, tuple[int, float]]:
    """``{kind: (column, factor to internal units)}`` of the reading columns."""
    out: dict[str, tuple[int, float]] = {}
    for i, raw in enumerate(header):
        name = raw.strip().lower()
        if name in ("station", "target", "face"):
            continue
        kind, _, unit = name.partition("_")
        units = _LENGTH_UNITS if kind == "d" else _ANGLE_UNITS
        if kind not in ("hz", "v", "d"):
            raise InvalidInput(
                f"{FIELD}.header",
                f"unknown column {raw!r}: use station, target, face and "
                "hz_<unit>, v_<unit>, d_<unit>",
            )
        if unit not in units:
            raise InvalidInput(
                f"{FIELD}.header", f"column {raw!r}: unknown unit {unit!r}; use {sorted(units)}"
            )
        out[kind] = (i, units[unit])
    if not out:
        raise InvalidInput(f"{FIELD}.header", "no reading column (hz_deg, v_deg, d_mm, ...)")
    return out


def read_observations(text: str, faces: str = "combine") -> list[Observation]:
    """The observations of a CSV text (see the module docstring)."""
    if faces not in ("combine", "separate"):
        raise InvalidInput("faces", "must be 'combine' or 'separate'")
    lines = [ln for ln in io.StringIO(text) if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(lines))
    if not rows:
        raise InvalidInput(FIELD, "is empty")
    header = [h.strip().lower() for h in rows[0]]
    for need in ("station", "target", "face"):
        if need not in header:
            raise InvalidInput(f"{FIELD}.header", f"the column {need!r} is missing")
    cols = _columns(rows[0])
    ist, itg, ifc = header.index("station"), header.index("target"), header.index("face")
    readings: dict[tuple[str, str, str], list[tuple[int, float]]] = defaultdict(list)
    for r, row in enumerate(rows[1:], start=2):
        where = f"{FIELD}.row{r}"
        if len(row) != len(header):
            raise InvalidInput(where, f"has {len(row)} fields; the header has {len(header)}")
        face_text = row[ifc].strip().lower()
        if face_text not in _FACES:
            raise InvalidInput(f"{where}.face", "is missing or not 1 or 2 (I or II)")
        face = _FACES[face_text]
        station, target = row[ist].strip(), row[itg].strip()
        if not station or not target:
            raise InvalidInput(where, "needs a station and a target")
        for kind, (c, factor) in cols.items():
            cell = row[c].strip()
            if not cell:
                continue
            try:
                value = float(cell) * factor
            except ValueError as exc:
                raise InvalidInput(f"{where}.{header[c]}", "is not a number") from exc
            if not math.isfinite(value):
                raise InvalidInput(f"{where}.{header[c]}", "is not a finite number")
            readings[(station, target, kind)].append((face, _face_one(kind, face, value)))
    return _observations(readings, faces)


def _face_one(kind: str, face: int, value: float) -> float:
    if face == 1 or kind == "d":
        return value
    return value - math.pi if kind == "hz" else 2 * math.pi - value


def _observations(
    readings: dict[tuple[str, str, str], list[tuple[int, float]]], faces: str
) -> list[Observation]:
    out: list[Observation] = []
    for (station, target, kind), values in readings.items():
        if faces == "separate" or len(values) == 1:
            out += [Observation(station, target, kind, v) for _, v in values]
            continue
        if kind == "hz":  # the mean direction, on the circle
            mean = math.atan2(
                sum(math.sin(v) for _, v in values), sum(math.cos(v) for _, v in values)
            )
        else:
            mean = sum(v for _, v in values) / len(values)
        out.append(Observation(station, target, kind, mean, None, len(values)))
    return out
