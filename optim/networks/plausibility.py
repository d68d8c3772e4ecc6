"""Are a CSV's readings in the units its header says?  Checked against the approximate
layout the request gives (stations and targets to a few decimetres), before any
adjustment: a ``d_m`` header over millimetre values, or ``hz_gon`` over degrees, would
otherwise end in a variance factor of 1e14 or 3e6 beside micrometre uncertainties.

For each reading kind, the readings are converted under every unit the kind can have and
compared with what the approximate layout predicts (:func:`predicted`):

* distances: the median ratio of the reading to the layout's distance;
* zenith angles: the median absolute difference;
* horizontal directions: per station, the spread of (reading - predicted) about its
  circular mean, which no station orientation (kappa) changes.

The header's unit is refused, naming the column and the likely unit, when another unit
fits the layout at least ten times better and the header's does not fit (distances more
than a factor 3 off, angles more than 1 degree: an approximate layout good to a few
decimetres at a few metres is off by degrees at most, and then no unit fits ten times
better, so nothing is refused).  A column that fits no unit is a warning.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.observations_csv import (
    _ANGLE_UNITS,
    _LENGTH_UNITS,
    FIELD,
    Column,
    CsvReadings,
    RawReading,
)

#: The header's unit does not fit when its misfit exceeds these (distance: a factor; the
#: angles: degrees), and another unit is named when it fits this many times better.
DISTANCE_FACTOR = 3.0
ANGLE_DEG = 1.0
BETTER = 10.0


def _rotation(omega: float, phi: float, kappa: float) -> np.ndarray:
    """``R_z(kappa) R_y(phi) R_x(omega)``, as :func:`optim.instruments.polar.rotation`."""
    co, so, cp, sp, ck, sk = (
        math.cos(omega),
        math.sin(omega),
        math.cos(phi),
        math.sin(phi),
        math.cos(kappa),
        math.sin(kappa),
    )
    rz = np.array([[ck, -sk, 0], [sk, ck, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, co, -so], [0, so, co]])
    return rz @ ry @ rx


def predicted(
    poses: dict[str, Sequence[float]], points: dict[str, Sequence[float]], obs: RawReading
) -> float:
    """The reading the approximate layout gives (rad, mm): polar.polar_readings in numpy."""
    pose = poses[obs.station]
    d = _rotation(*pose[3:6]).T @ (np.asarray(points[obs.target]) - np.asarray(pose[:3]))
    if obs.kind == "hz":
        return math.atan2(-d[1], d[0])
    if obs.kind == "v":
        return math.atan2(math.hypot(d[0], d[1]), d[2])
    return float(np.linalg.norm(d))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def misfit(kind: str, read: np.ndarray, layout: np.ndarray, stations: np.ndarray) -> float:
    """How far readings (internal units) are from the layout's: a factor for distances
    (>= 1), degrees for angles."""
    if kind == "d":
        ratio = np.median(read / np.maximum(layout, 1e-9))
        return float(max(ratio, 1 / ratio)) if ratio > 0 else math.inf
    if kind == "v":
        return float(np.degrees(np.median(np.abs(_wrap(read - layout)))))
    spread = []
    for s in np.unique(stations):
        diff = _wrap(read[stations == s] - layout[stations == s])
        mean = math.atan2(np.sin(diff).mean(), np.cos(diff).mean())
        spread.append(np.abs(_wrap(diff - mean)))
    return float(np.degrees(np.median(np.concatenate(spread))))


def json_readings(observations: Sequence[Mapping[str, Any]]) -> CsvReadings:
    """A request's JSON observations as the unit check reads a CSV's: each kind a column in
    the JSON unit (deg, mm)."""
    raw = [
        RawReading(o["station"], o["target"], o["kind"], float(o["value"]))
        for o in observations
        if o.get("value") is not None
    ]
    columns = {
        kind: Column(-1, f"{kind} values", kind, unit, factor)
        for kind, unit, factor in (
            ("hz", "deg", _ANGLE_UNITS["deg"]),
            ("v", "deg", _ANGLE_UNITS["deg"]),
            ("d", "mm", 1.0),
        )
    }
    return CsvReadings([], columns, raw)


def check_units(
    readings: CsvReadings,
    poses: dict[str, Sequence[float]],
    points: dict[str, Sequence[float]],
    field: str = FIELD,
) -> list[str]:
    """Refuse a column whose unit the layout contradicts (naming the likely unit); the
    warnings for a column that fits no unit (the layout may be too rough to tell).  The
    face-1 readings are compared (a face-2 reading's turn depends on the unit).  ``field``
    ``observations``: the JSON observations (:func:`json_readings`), whose unit is fixed."""
    warnings = []
    for kind, col in readings.columns.items():
        if kind not in ("hz", "v", "d"):  # a derived reading: its V and D are checked
            continue
        rows = [
            o
            for o in readings.face_one
            if o.kind == kind and o.station in poses and o.target in points
        ]
        if len(rows) < 3:
            continue
        raw = np.array([o.value for o in rows])  # the values as written
        layout = np.array([predicted(poses, points, o) for o in rows])
        stations = np.array([o.station for o in rows])
        units = _LENGTH_UNITS if kind == "d" else _ANGLE_UNITS
        fit = {u: misfit(kind, raw * f, layout, stations) for u, f in units.items()}
        limit = DISTANCE_FACTOR if kind == "d" else ANGLE_DEG
        best = min(fit, key=lambda u: fit[u])
        given = fit[col.unit]
        if given <= limit:
            continue
        what = "times off the layout's distances" if kind == "d" else "degrees from the layout's"
        if best != col.unit and fit[best] <= limit and fit[best] * BETTER <= given:
            fix = (
                f"Name the column {kind}_{best}."
                if field == FIELD
                else f"Give them in {col.unit}, the unit of a JSON {kind} value."
            )
            raise InvalidInput(
                f"{FIELD}.header" if field == FIELD else field,
                f"{'column ' + repr(col.name) if field == FIELD else 'the ' + col.name}: read "
                f"as {col.unit}, the {kind} readings are {given:.3g} {what} (median); as "
                f"{best} they fit it ({fit[best]:.3g}). Are they in {best}? {fix}",
            )
        warnings.append(
            f"column {col.name!r}: the {kind} readings are {given:.3g} {what} (median), in "
            "any unit: check the approximate layout and the readings"
        )
    return warnings
