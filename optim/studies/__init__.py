"""The studies: one module per measurement set-up of the thesis (a model, its observation
specs and its closed form) and one per analysis of a robot model.

The set-up studies are :data:`STUDIES`; :mod:`optim.catalogue` lists every study the
service serves, the analysis ones and the calibration ones included.
"""

from __future__ import annotations

from caldoe.optim.errors import InvalidInput as _InvalidInput
from caldoe.optim.studies.base import (
    AnalysisStudy,
    BuiltStudy,
    LabParameter,
    ObservationSpec,
    Quantity,
    Rule,
    SetupVariable,
    Study,
    build,
)
from caldoe.optim.studies.joint_angle import JOINT_ANGLE
from caldoe.optim.studies.joint_orientation import JOINT_ORIENTATION
from caldoe.optim.studies.joint_stiffness import JOINT_STIFFNESS
from caldoe.optim.studies.link_compliance import LINK_COMPLIANCE
from caldoe.optim.studies.link_parameters import LINK_PARAMETERS
from caldoe.optim.studies.point import POINT
from caldoe.optim.studies.precalibration import PRECALIBRATION

#: Every set-up study (analyze and optimize) by name.
STUDIES: dict[str, Study] = {
    s.name: s
    for s in (
        PRECALIBRATION,
        POINT,
        JOINT_ORIENTATION,
        LINK_PARAMETERS,
        JOINT_ANGLE,
        JOINT_STIFFNESS,
        LINK_COMPLIANCE,
    )
}


def get_study(name: str) -> Study:
    """The study called ``name``; :class:`InvalidInput` naming the field ``study`` otherwise."""
    try:
        return STUDIES[name]
    except KeyError as exc:
        raise _InvalidInput("study", f"unknown study {name!r}; known: {sorted(STUDIES)}") from exc


__all__ = [
    "JOINT_ANGLE",
    "JOINT_ORIENTATION",
    "JOINT_STIFFNESS",
    "LINK_COMPLIANCE",
    "LINK_PARAMETERS",
    "POINT",
    "PRECALIBRATION",
    "STUDIES",
    "AnalysisStudy",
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
