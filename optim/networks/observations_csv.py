"""Measured polar observations from a CSV file, as trackers and total stations export them.

One row per pointing: ``station, target, face`` and any of the readings, each column named
with its unit: ``hz_deg`` / ``hz_gon`` / ``hz_rad``, ``v_deg`` / ``v_gon`` / ``v_rad``
(zenith angle), ``d_mm`` / ``d_m`` (slope distance).  ``face`` is 1 or 2 (face left / face
right, "I" and "II" also read).  A face-2 reading is first turned into its face-1
equivalent, ``Hz - 180 deg`` and ``360 deg - V``; then the two faces of a pointing are

* ``combine``: averaged into one observation each (their standard deviation divided by
  sqrt 2, the mean of two independent readings), or
* ``separate``: kept as two observations.

An optional ``th_mm`` (or ``th_m``) column gives the reflector's height above the target's
mark (a total station's target height); an optional ``group`` column names each reading's
variance-component group (a reading without one is in its instrument kind's and reading
kind's).

Lines starting with ``#`` are comments (the instrument, the date, the operator).  The
file is read as spreadsheets write it: a UTF-8 byte-order mark is skipped, any line end
(LF, CRLF, CR) ends a line, and the fields are separated by commas, or by semicolons or
tabs when the header has no comma (then a decimal comma, ``12,5``, also reads as 12.5).

Every refusal names the file's line and column (``observations_csv.line7.hz_deg``):
a number that is not one (``1_0``, ``12,5`` in a comma-separated file, with a hint), a
value beyond the JSON field's bounds (|value| <= 1e6 deg or mm; a distance must be
positive), a row with too few or too many fields, two columns for one reading, a missing
column.  Each observation keeps its line (and face, when kept separate), so later checks
(an unknown station) name the line too.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from collections import defaultdict
from dataclasses import dataclass

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.model import LENGTH_KINDS, Observation

FIELD = "observations_csv"
_ANGLE_UNITS = {"deg": math.pi / 180.0, "gon": math.pi / 200.0, "rad": 1.0}
_LENGTH_UNITS = {"mm": 1.0, "m": 1000.0}
_FACES = {"1": 1, "2": 2, "i": 1, "ii": 2}
#: The JSON observation's bound, in its units (deg, mm): the CSV's values get the same.
BOUND = 1e6
#: The longest line read: a reading's line is tens of characters.
MAX_LINE = 10_000
NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
DECIMAL_COMMA = re.compile(r"[+-]?\d+,\d+([eE][+-]?\d+)?")


@dataclass(frozen=True)
class Column:
    """A reading column: its header name, its kind (hz, v, d), its unit and the factor to
    internal units (rad, mm)."""

    index: int
    name: str
    kind: str
    unit: str
    factor: float


def _columns(header: list[str]) -> dict[str, Column]:
    """``{kind: Column}`` of the reading columns."""
    out: dict[str, Column] = {}
    for i, raw in enumerate(header):
        name = raw.strip().lower()
        if name in ("station", "target", "face", "group", "th_mm", "th_m"):
            continue
        kind, _, unit = name.partition("_")
        units = _LENGTH_UNITS if kind in LENGTH_KINDS else _ANGLE_UNITS
        if kind not in ("hz", "v", "d", "hd", "dz"):
            raise InvalidInput(
                f"{FIELD}.header",
                f"unknown column {raw!r} (column {i + 1}): use station, target, face and "
                "hz_<unit>, v_<unit>, d_<unit>, hd_<unit>, dz_<unit>",
            )
        if unit not in units:
            raise InvalidInput(
                f"{FIELD}.header",
                f"column {raw!r} (column {i + 1}): unknown unit {unit!r}; use {sorted(units)}",
            )
        if kind in out:
            raise InvalidInput(
                f"{FIELD}.header",
                f"columns {out[kind].name!r} and {name!r} both give the {kind} reading: keep one",
            )
        out[kind] = Column(i, name, kind, unit, units[unit])
    if not out:
        raise InvalidInput(f"{FIELD}.header", "no reading column (hz_deg, v_deg, d_mm, ...)")
    if "v" not in out and "dz" not in out:
        raise InvalidInput(
            f"{FIELD}.header",
            "no zenith-angle column (v_deg, v_gon or v_rad) and no height difference (dz_mm): "
            "each target's height needs one",
        )
    return out


def delimiter_of(header_line: str) -> str:
    """Commas; a header without one separated by semicolons or tabs is read with those."""
    if "," in header_line:
        return ","
    for d in (";", "\t"):
        if d in header_line:
            return d
    return ","


def numbered_lines(text: str, field: str = FIELD) -> list[tuple[int, str]]:
    """The file's lines that hold data, with their line numbers (1-based): a byte-order
    mark skipped, any line end, comments and blank lines left out (``field``: the
    request field the file came in, for the refusals)."""
    out = []
    for n, line in enumerate(text.lstrip("\ufeff").splitlines(), start=1):
        if len(line) > MAX_LINE:
            raise InvalidInput(
                f"{field}.line{n}",
                f"line {n} is {len(line)} characters long; a reading's line has at most {MAX_LINE}",
            )
        if line.strip() and not line.lstrip().startswith("#"):
            out.append((n, line))
    return out


def split_line(n: int, line: str, delimiter: str, field: str = FIELD) -> list[str]:
    """One data line's fields (refused naming the line when it is not CSV)."""
    try:
        return next(csv.reader([line], delimiter=delimiter))
    except csv.Error as exc:  # an unclosed quote, a stray NUL
        raise InvalidInput(f"{field}.line{n}", f"line {n} cannot be read as CSV: {exc}") from exc


def decimal(cell: str, delimiter: str, where: str, said: str) -> float:
    """A cell as a plain decimal number (a decimal comma where the fields are not
    comma-separated), or a refusal of ``where`` (``said``: its line and column in words)
    with a hint: no '_' separators, no decimal comma in a comma-separated file."""
    text = cell.strip()
    if delimiter != "," and DECIMAL_COMMA.fullmatch(text):
        text = text.replace(",", ".")
    if not NUMBER.fullmatch(text):
        hint = ""
        if "_" in text:
            hint = ": write the digits without '_'"
        elif "," in text:
            hint = ": write a decimal point (12.5), or separate the fields with ';'"
        elif not text:
            hint = ": the cell is empty"
        raise InvalidInput(where, f"{said}: {cell!r} is not a number{hint}")
    return float(text)


def _number(cell: str, n: int, column: Column, delimiter: str, allow_zero: bool = False) -> float:
    """A cell's value in internal units, refused naming line and column unless it is a
    plain decimal number within the JSON field's bounds."""
    where = f"{FIELD}.line{n}.{column.name}"
    value = decimal(cell, delimiter, where, f"line {n}, column {column.name!r}")
    length = column.kind in LENGTH_KINDS
    api = value * column.factor if length else value * column.factor / (math.pi / 180.0)
    if not math.isfinite(value) or abs(api) > BOUND:
        unit = "mm" if length else "deg"
        hint = ""
        if column.unit in ("m", "rad"):
            smaller = "mm" if column.unit == "m" else "deg"
            hint = f"; is the column in {smaller}? Name it {column.kind}_{smaller}"
        raise InvalidInput(
            where,
            f"line {n}, column {column.name!r}: {cell} {column.unit} is beyond +-{BOUND:g} "
            f"{unit} (the bound of a JSON observation's value){hint}",
        )
    if column.kind in ("d", "hd") and value <= 0 and not (allow_zero and value == 0):
        what = "a slope distance" if column.kind == "d" else "a horizontal distance"
        raise InvalidInput(where, f"line {n}, column {column.name!r}: {what} must be positive")
    return value * column.factor


@dataclass(frozen=True)
class RawReading:
    """A face-1 reading as the file wrote it (in the column's unit), for the unit check."""

    station: str
    target: str
    kind: str
    value: float


@dataclass(frozen=True)
class CsvReadings:
    """The observations of a CSV file, its reading columns and its face-1 readings as
    written (for :func:`caldoe.optim.networks.plausibility.check_units`)."""

    observations: list[Observation]
    columns: dict[str, Column]
    face_one: list[RawReading]


def read_observations(text: str, faces: str = "combine") -> list[Observation]:
    """The observations of a CSV text (see the module docstring)."""
    return read_csv(text, faces).observations


def read_csv(text: str, faces: str = "combine") -> CsvReadings:
    """The observations of a CSV text and its reading columns."""
    if faces not in ("combine", "separate"):
        raise InvalidInput("faces", "must be 'combine' or 'separate'")
    lines = numbered_lines(text)
    if not lines:
        raise InvalidInput(FIELD, "has no header and no readings (only comments or blank lines)")
    first, header_line = lines[0]
    delimiter = delimiter_of(header_line)
    raw_header = split_line(first, header_line, delimiter)
    header = [h.strip().lower() for h in raw_header]
    for need in ("station", "target", "face"):
        if need not in header:
            raise InvalidInput(
                f"{FIELD}.header",
                f"the column {need!r} is missing (line {first} reads {header_line[:80]!r}; "
                "the header names station, target, face and the readings, separated by "
                "commas)",
            )
    cols = _columns(raw_header)
    ist, itg, ifc = header.index("station"), header.index("target"), header.index("face")
    igr = header.index("group") if "group" in header else None
    ith = next((header.index(h) for h in ("th_mm", "th_m") if h in header), None)
    th_factor = 1000.0 if "th_m" in header else 1.0
    heights: dict[tuple[str, str, str], float] = {}
    groups: dict[tuple[str, str, str], str] = {}
    readings: dict[tuple[str, str, str], list[tuple[int, float, int]]] = defaultdict(list)
    face_one: list[RawReading] = []
    units: dict[str, str] = {}
    if len(lines) == 1:
        raise InvalidInput(FIELD, f"has a header (line {first}) but no readings")
    for n, line in lines[1:]:
        row = split_line(n, line, delimiter)
        where = f"{FIELD}.line{n}"
        if len(row) != len(header):
            hint = ""
            if len(row) > len(header) and delimiter == ",":
                hint = ": a decimal comma? write 12.5, not 12,5 (or separate the fields with ';')"
            raise InvalidInput(
                where,
                f"line {n} has {len(row)} fields; the header (line {first}) has "
                f"{len(header)}{hint}",
            )
        face_text = row[ifc].strip().lower()
        if face_text not in _FACES:
            raise InvalidInput(
                f"{where}.face", f"line {n}, column 'face': is missing or not 1 or 2 (I or II)"
            )
        face = _FACES[face_text]
        station, target = row[ist].strip(), row[itg].strip()
        if not station or not target:
            raise InvalidInput(where, f"line {n} needs a station and a target")
        for kind, col in cols.items():
            cell = row[col.index].strip()
            if not cell:
                continue
            value = _number(cell, n, col, delimiter)
            readings[(station, target, kind)].append((face, _face_one(kind, face, value), n))
            if igr is not None and row[igr].strip():
                groups.setdefault((station, target, kind), row[igr].strip())
            if ith is not None and row[ith].strip():
                th_col = Column(ith, header[ith], "d", "mm", th_factor)
                th = _number(row[ith].strip(), n, th_col, delimiter, allow_zero=True)
                if heights.setdefault((station, target, kind), th) != th:
                    raise InvalidInput(
                        f"{where}.{header[ith]}",
                        f"line {n}: the two faces of {station}>{target} name different target "
                        "heights",
                    )
            units[kind] = col.unit
            if face == 1:
                face_one.append(RawReading(station, target, kind, value / col.factor))
    observations = [
        dataclasses.replace(
            o,
            unit=units.get(o.kind),
            group=groups.get((o.station, o.target, o.kind)),
            target_height=heights.get((o.station, o.target, o.kind), 0.0),
        )
        for o in _observations(readings, faces)
    ]
    return CsvReadings(observations, cols, face_one)


def _face_one(kind: str, face: int, value: float) -> float:
    if face == 1 or kind in LENGTH_KINDS:  # a distance reads the same in both faces
        return value
    return value - math.pi if kind == "hz" else 2 * math.pi - value


def _observations(
    readings: dict[tuple[str, str, str], list[tuple[int, float, int]]], faces: str
) -> list[Observation]:
    out: list[Observation] = []
    for (station, target, kind), values in readings.items():
        if faces == "separate" or len(values) == 1:
            out += [Observation(station, target, kind, v, line=n, face=f) for f, v, n in values]
            continue
        if kind == "hz":  # the mean direction, on the circle
            mean = math.atan2(
                sum(math.sin(v) for _, v, _ in values), sum(math.cos(v) for _, v, _ in values)
            )
        else:
            mean = sum(v for _, v, _ in values) / len(values)
        first_line = min(n for _, _, n in values)
        out.append(Observation(station, target, kind, mean, None, len(values), line=first_line))
    return out
