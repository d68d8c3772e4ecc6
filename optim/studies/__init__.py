"""The study catalogue: one module per measurement set-up of the thesis.

The service reads :data:`STUDIES` to serve every study without special cases.
"""

from __future__ import annotations

from caldoe.optim.errors import InvalidInput as _InvalidInput
from caldoe.optim.studies import cross_coupling as _cross_coupling
from caldoe.optim.studies import dynamics as _dynamics
from caldoe.optim.studies import identification as _identification
from caldoe.optim.studies import inverse_kinematics as _inverse_kinematics
from caldoe.optim.studies import joint_correction as _joint_correction
from caldoe.optim.studies import joint_curves as _joint_curves
from caldoe.optim.studies import joint_misalignment as _joint_misalignment
from caldoe.optim.studies import misalignment as _misalignment
from caldoe.optim.studies import pose_design as _pose_design
from caldoe.optim.studies import positioning_accuracy as _positioning_accuracy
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


#: Studies that only analyze, by name.
ANALYSIS_STUDIES: dict[str, AnalysisStudy] = {
    m.NAME: AnalysisStudy(m.NAME, m.TITLE, m.REFERENCE, m.run)
    for m in (
        _positioning_accuracy,
        _misalignment,
        _inverse_kinematics,
        _identification,
        _pose_design,
        _cross_coupling,
        _joint_misalignment,
        _dynamics,
        _joint_correction,
    )
}
ANALYSIS_STUDIES |= {name: AnalysisStudy(name, *rest) for name, *rest in _joint_curves.STUDIES}


def get_study(name: str) -> Study:
    """The study called ``name``; :class:`InvalidInput` naming the field ``study`` otherwise."""
    try:
        return STUDIES[name]
    except KeyError as exc:
        raise _InvalidInput("study", f"unknown study {name!r}; known: {sorted(STUDIES)}") from exc


__all__ = [
    "ANALYSIS_STUDIES",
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
