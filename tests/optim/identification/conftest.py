"""Shared set-ups: the thesis's PUMA in R_f and a pre-calibrated theodolite pair."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.chain import given
from caldoe.optim.identification import CalibrationModel, TheodolitePair
from caldoe.optim.instruments import Instrument
from caldoe.optim.kinematics import preset, puma_joints_from_controller

#: Seed 001 Fig. 6.4: the eight joint-angle sets read from the controller (degrees).
FIG_6_4 = np.array(
    [
        (-80.05, 14.00, 64.00, 10.00, 55.00, 100.10),
        (-78.05, 23.00, 56.00, 25.00, 45.00, 82.00),
        (-81.05, -46.00, 140.00, 60.00, 35.00, 10.00),
        (-82.05, -14.00, 160.00, -30.00, 25.00, 62.00),
        (-83.05, -25.00, 44.00, -10.00, 75.00, 52.00),
        (-77.05, -38.00, 27.00, 50.00, 85.00, 43.00),
        (-79.51, 6.00, 76.00, 40.00, 70.00, 110.00),
        (-82.51, -57.00, 62.00, 30.00, 60.00, 31.00),
    ]
)
#: The thesis's d1, d2, d3, a1, a2 are this chain's d2, d4, d6, a2, a3.
THESIS_SET = ("d2", "d4", "d6", "a2", "a3", "X_t", "Y_t", "X_c1", "Y_c1", "Z_c1")


def fig_6_4_joints() -> np.ndarray:
    return puma_joints_from_controller(FIG_6_4)


@pytest.fixture(scope="session")
def pair() -> TheodolitePair:
    """3" theodolites on the Fig. 5.4 baseline (L = 1609.9 mm, errors 0.3 mm, 0.013 and
    0.010 deg taken as standard uncertainties)."""
    baseline = given(
        ["L", "gamma1", "gamma2"],
        ["mm", "deg", "deg"],
        [1609.9, -1.489, 1.356],
        np.diag([0.3, 0.013, 0.010]) ** 2,
    )
    return TheodolitePair(Instrument(), baseline)


def thesis_model(identify: tuple[str, ...] = THESIS_SET) -> CalibrationModel:
    """The nominal PUMA (a2 = +20.3 as chapter 6 has it) 2.5 m in front of the theodolites,
    with the tool point X_t = 700, Y_t = 50 mm."""
    puma = preset("puma560_thesis")
    p = puma.nominal_parameters.copy()
    p[5 * 2 + 2] = 20.3
    return CalibrationModel(
        puma.with_parameters(p),
        placement=(800.0, 2500.0, -300.0, 0.0, 0.0, 0.0),
        tool_point=(700.0, 50.0, 0.0),
        identify=identify,
    )
