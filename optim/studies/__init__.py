"""The study catalogue: one module per measurement set-up of the thesis.

The service reads :data:`STUDIES` to serve every study without special cases.
"""

from __future__ import annotations

from optim.errors import InvalidInput as _InvalidInput
from optim.studies.base import (
    BuiltStudy,
    LabParameter,
    ObservationSpec,
    Quantity,
    Rule,
    SetupVariable,
    Study,
    build,
)
from optim.studies.point import POINT
from optim.studies.precalibration import PRECALIBRATION

#: Every study by name.
STUDIES: dict[str, Study] = {s.name: s for s in (PRECALIBRATION, POINT)}


def get_study(name: str) -> Study:
    """The study called ``name``; :class:`InvalidInput` naming the field ``study`` otherwise."""
    try:
        return STUDIES[name]
    except KeyError as exc:
        raise _InvalidInput("study", f"unknown study {name!r}; known: {sorted(STUDIES)}") from exc


__all__ = [
    "POINT",
    "PRECALIBRATION",
    "STUDIES",
    "BuiltStudy",
    "LabParameter",
    "ObservationSpec",
    "Quantity",
    "Rule",
    "SetupVariable",
    "Study",
    "build",
    "get_study",
]
