"""Measured robot poses from a CSV file: one measured point a line.

The header names each column with its unit::

    # WAM, GTS3800 tracker, 2025-03-14
    pose,target,q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,q7_deg,X_mm,Y_mm,Z_mm
    0,SMR1,111.07,-87.89,-92.92,120.68,-2.17,-61.64,0.40,571.861,-309.193,4.520

* ``pose`` (or ``id``): the pose's name.  A pose measured again (the same ``pose`` and
  ``target`` on another line) is a repeated measurement: each line is a reading, and
  validation reports ISO 9283 pose accuracy and repeatability from them;
* ``target`` (optional): the SMR measured, when a pose carries several (each SMR gets its
  own identified offset);
* ``q1_<unit> .. qn_<unit>``: the joint readings, ``deg`` or ``rad`` (``mm`` or ``m`` for
  a prismatic joint), every joint from 1 to n;
* ``X_<unit>, Y_<unit>, Z_<unit>``: the measured point, ``mm`` or ``m``, in the robot's
  base frame or the instrument's (the identified base transform joins them);
* optionally the point's uncertainty: ``sx_mm, sy_mm, sz_mm`` (standard deviations) or the
  six ``cov_xx_mm2, cov_xy_mm2, cov_xz_mm2, cov_yy_mm2, cov_yz_mm2, cov_zz_mm2`` (the
  weighting ``per_point`` uses them).

Lines starting with ``#`` are comments; a byte-order mark and any line end are read, and
fields are separated by commas, or by semicolons or tabs when the header has no comma
(then a decimal comma also reads).  Every refusal names the line and the column
(``poses_csv.line7.q3_deg``): an unknown column or unit, a missing joint, a cell that is
not a number (with a hint for a decimal comma), a row with too few or too many fields.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.observations_csv import (
    decimal,
    delimiter_of,
    numbered_lines,
    split_line,
)

FIELD = "poses_csv"
#: The bound of a CSV value in the API's units (deg, mm), as the JSON fields have.
BOUND = 1e6
_JOINT = re.compile(r"q(\d+)_([a-z]+)")
_ANGLE = {"deg": math.pi / 180.0, "rad": 1.0}
_LENGTH = {"mm": 1.0, "m": 1000.0}
_COV = ("xx", "xy", "xz", "yy", "yz", "zz")


@dataclass(frozen=True)
class MeasuredPoses:
    """The file's readings, one row per line: ``pose`` and ``target`` names, joint values
    ``q`` (n, dof; rad, or mm for a prismatic joint), the measured point ``xyz`` (n, 3, mm),
    its covariance (n, 3, 3, mm^2) when the file gives one, and the file's ``lines``."""

    pose: tuple[str, ...]
    target: tuple[str, ...]
    q: np.ndarray
    xyz: np.ndarray
    cov: np.ndarray | None
    lines: tuple[int, ...]
    joint_units: tuple[str, ...]

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return len(self.pose)

    def subset(self, rows: np.ndarray) -> MeasuredPoses:
        """The readings of ``rows`` (indices into this file's rows)."""
        rows = np.asarray(rows, dtype=int)
        return MeasuredPoses(
            tuple(self.pose[i] for i in rows),
            tuple(self.target[i] for i in rows),
            self.q[rows],
            self.xyz[rows],
            None if self.cov is None else self.cov[rows],
            tuple(self.lines[i] for i in rows),
            self.joint_units,
        )


@dataclass(frozen=True)
class _Layout:
    pose: int
    target: int | None
    joints: list[tuple[int, str, float]]  # (column, name, factor), joint 1 first
    point: list[tuple[int, str, float]]  # X, Y, Z
    std: list[tuple[int, str]] | None
    cov: list[tuple[int, str]] | None
    width: int


def _layout(header: list[str], field: str) -> _Layout:
    names = [h.strip() for h in header]
    lower = [h.lower() for h in names]
    where = f"{field}.header"
    pose = next((i for i, h in enumerate(lower) if h in ("pose", "id")), None)
    if pose is None:
        raise InvalidInput(where, "the column 'pose' (the pose's name; or 'id') is missing")
    target = lower.index("target") if "target" in lower else None
    joints: dict[int, tuple[int, str, float]] = {}
    point: dict[str, tuple[int, str, float]] = {}
    std: dict[str, tuple[int, str]] = {}
    cov: dict[str, tuple[int, str]] = {}
    for i, h in enumerate(lower):
        if i in (pose, target):
            continue
        stem, _, unit = h.partition("_")
        m = _JOINT.fullmatch(h)
        if m:
            k, unit = int(m.group(1)), m.group(2)
            units = {**_ANGLE, **_LENGTH}
            if unit not in units:
                raise InvalidInput(
                    where,
                    f"column {names[i]!r} (column {i + 1}): unknown unit {unit!r}; use deg or "
                    "rad (mm or m for a prismatic joint)",
                )
            if k in joints:
                raise InvalidInput(where, f"joint {k} has two columns ({names[i]!r})")
            joints[k] = (i, names[i], units[unit])
        elif stem in ("x", "y", "z") and unit:
            if unit not in _LENGTH:
                raise InvalidInput(
                    where,
                    f"column {names[i]!r} (column {i + 1}): unknown unit {unit!r}; use mm or m",
                )
            if stem in point:
                raise InvalidInput(where, f"the coordinate {stem.upper()} has two columns")
            point[stem] = (i, names[i], _LENGTH[unit])
        elif h in ("sx_mm", "sy_mm", "sz_mm"):
            std[h[1]] = (i, names[i])
        elif h.startswith("cov_") and h.endswith("_mm2") and h[4:-4] in _COV:
            cov[h[4:-4]] = (i, names[i])
        else:
            raise InvalidInput(
                where,
                f"unknown column {names[i]!r} (column {i + 1}): use pose, target, "
                "q1_deg .. qn_deg, X_mm, Y_mm, Z_mm and optionally sx_mm, sy_mm, sz_mm or "
                "cov_xx_mm2 .. cov_zz_mm2",
            )
    if not joints:
        raise InvalidInput(where, "no joint columns: name them q1_deg, q2_deg, ... (or _rad)")
    missing = [k for k in range(1, max(joints) + 1) if k not in joints]
    if missing:
        raise InvalidInput(
            where, f"the column of joint {missing[0]} (q{missing[0]}_deg) is missing"
        )
    for c in "xyz":
        if c not in point:
            raise InvalidInput(
                where, f"the column '{c.upper()}_mm' (the measured point) is missing"
            )
    if std and len(std) != 3:
        raise InvalidInput(where, "give all three of sx_mm, sy_mm, sz_mm, or none")
    if cov and len(cov) != 6:
        raise InvalidInput(where, f"give all six covariance columns cov_{{{','.join(_COV)}}}_mm2")
    if std and cov:
        raise InvalidInput(where, "give standard deviations or covariances, not both")
    return _Layout(
        pose,
        target,
        [joints[k] for k in sorted(joints)],
        [point[c] for c in "xyz"],
        [std[c] for c in "xyz"] if std else None,
        [cov[c] for c in _COV] if cov else None,
        len(names),
    )


def _number(cell: str, n: int, column: str, delimiter: str, field: str) -> float:
    where = f"{field}.line{n}.{column}"
    value = decimal(cell, delimiter, where, f"line {n}, column {column!r}")
    if not math.isfinite(value) or abs(value) > BOUND:
        raise InvalidInput(where, f"line {n}, column {column!r}: {cell} is beyond +-{BOUND:g}")
    return value


def read_poses(text: str, field: str = FIELD) -> MeasuredPoses:
    """The measured poses of a CSV file (module docstring), refused naming line and column."""
    lines = numbered_lines(text, field)
    if not lines:
        raise InvalidInput(field, "the file has no header line and no readings")
    (h_line, header), *rows = lines
    delimiter = delimiter_of(header)
    lay = _layout(split_line(h_line, header, delimiter, field), field)
    if not rows:
        raise InvalidInput(field, "the file has a header but no readings")
    names, targets, q, xyz, covs, numbers = [], [], [], [], [], []
    for n, line in rows:
        cells = split_line(n, line, delimiter, field)
        if len(cells) != lay.width:
            few = "few" if len(cells) < lay.width else "many"
            raise InvalidInput(
                f"{field}.line{n}",
                f"line {n} has {len(cells)} fields, the header {lay.width}: too {few}",
            )
        name = cells[lay.pose].strip()
        if not name:
            raise InvalidInput(f"{field}.line{n}.pose", f"line {n}: the pose has no name")
        names.append(name)
        targets.append(cells[lay.target].strip() or "SMR" if lay.target is not None else "SMR")
        q.append([_number(cells[i], n, c, delimiter, field) * f for i, c, f in lay.joints])
        xyz.append([_number(cells[i], n, c, delimiter, field) * f for i, c, f in lay.point])
        if lay.std:
            s = [_number(cells[i], n, c, delimiter, field) for i, c in lay.std]
            if min(s) <= 0:
                raise InvalidInput(
                    f"{field}.line{n}.{lay.std[int(np.argmin(s))][1]}",
                    f"line {n}: a standard deviation must be positive",
                )
            covs.append(np.diag(np.square(s)))
        elif lay.cov:
            xx, xy, xz, yy, yz, zz = (_number(cells[i], n, c, delimiter, field) for i, c in lay.cov)
            m = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
            if np.linalg.eigvalsh(m)[0] <= 0:
                raise InvalidInput(
                    f"{field}.line{n}.{lay.cov[0][1]}",
                    f"line {n}: the covariance is not positive definite",
                )
            covs.append(m)
        numbers.append(n)
    units = tuple(c.rpartition("_")[2] for _, c, _ in lay.joints)
    return MeasuredPoses(
        tuple(names),
        tuple(targets),
        np.array(q, dtype=float),
        np.array(xyz, dtype=float),
        np.array(covs) if covs else None,
        tuple(numbers),
        units,
    )


def write_poses(poses: MeasuredPoses) -> str:
    """The readings as this module's CSV (joints in degrees, or mm, points in mm)."""
    dof = poses.dof
    head = ["pose", "target"]
    head += [f"q{k + 1}_{'mm' if u in _LENGTH else 'deg'}" for k, u in enumerate(poses.joint_units)]
    head += ["X_mm", "Y_mm", "Z_mm"]
    out = [",".join(head)]
    for i in range(len(poses)):
        qs = [
            poses.q[i, k] / (_LENGTH[u] if u in _LENGTH else math.pi / 180.0)
            for k, u in zip(range(dof), poses.joint_units, strict=True)
        ]
        cells = [poses.pose[i], poses.target[i], *(f"{v:.10g}" for v in qs)]
        cells += [f"{v:.6f}" for v in poses.xyz[i]]
        out.append(",".join(cells))
    return "\n".join(out) + "\n"
