"""Every study the service serves: the set-up studies (analyze, optimize, sweep) and the
studies that only analyze, the calibration ones (:mod:`optim.calibration`) among them.

The top of the numerical core: it names the studies of every layer below, so the service
serves each without special cases.
"""

from __future__ import annotations

from caldoe.optim.calibration import identification as _identification
from caldoe.optim.calibration import joint_correction as _joint_correction
from caldoe.optim.calibration import pose_design as _pose_design
from caldoe.optim.network_design import study as _network_design
from caldoe.optim.networks import study as _network
from caldoe.optim.robotcal import study as _robot_calibration
from caldoe.optim.studies import STUDIES, AnalysisStudy, Study, get_study
from caldoe.optim.studies import cross_coupling as _cross_coupling
from caldoe.optim.studies import dynamics as _dynamics
from caldoe.optim.studies import inverse_kinematics as _inverse_kinematics
from caldoe.optim.studies import joint_curves as _joint_curves
from caldoe.optim.studies import joint_misalignment as _joint_misalignment
from caldoe.optim.studies import misalignment as _misalignment
from caldoe.optim.studies import positioning_accuracy as _positioning_accuracy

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
        _network,
        _network_design,
        _robot_calibration,
    )
}
ANALYSIS_STUDIES |= {name: AnalysisStudy(name, *rest) for name, *rest in _joint_curves.STUDIES}

__all__ = ["ANALYSIS_STUDIES", "STUDIES", "AnalysisStudy", "Study", "get_study"]
