"""Misalignment terms between two joints (thesis 4.3.10-4.3.11) from joint_orientation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.analysis import analyze
from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput
from caldoe.optim.studies import JOINT_ORIENTATION, PRECALIBRATION

RUN = ANALYSIS_STUDIES["joint_misalignment"].run


def _orientation(a) -> dict:  # type: ignore[no-untyped-def, type-arg]
    idx = [a.covariance_names.index(n) for n in ("theta_x", "theta_y", "theta_z")]
    cov = np.asarray(a.covariance)[np.ix_(idx, idx)]
    return {
        **{n: a.estimate(n).value for n in ("theta_x", "theta_y", "theta_z")},
        "covariance": cov.tolist(),
    }


def test_terms_from_two_measured_joints_and_their_uncertainty() -> None:
    pre = analyze(PRECALIBRATION)
    j1 = analyze(JOINT_ORIENTATION, setup={"theta_x": 0.2, "theta_y": 0.1, "theta_z": 1.0},
                 inputs=pre.source)  # fmt: skip
    j2 = analyze(JOINT_ORIENTATION, setup={"theta_x": 0.5, "theta_y": -0.3, "theta_z": 1.4},
                 inputs=pre.source)  # fmt: skip
    r = RUN({"joint": _orientation(j2), "previous": _orientation(j1)})
    assert r["delta_alpha_deg"] == pytest.approx(0.3)
    assert r["delta_theta_deg"] == pytest.approx(math.hypot(0.4, 0.4))
    # independent joints: the variances add
    ux = math.hypot(j1.estimate("theta_x").standard_uncertainty,
                    j2.estimate("theta_x").standard_uncertainty)  # fmt: skip
    assert r["delta_alpha_std_deg"] == pytest.approx(ux, rel=1e-9)
    # Monte Carlo of the first-order uncertainty of Delta theta
    rng = np.random.default_rng(0)
    c = np.asarray(_orientation(j1)["covariance"]) + np.asarray(_orientation(j2)["covariance"])
    d = rng.multivariate_normal([0.3, -0.4, 0.4], c, 200_000)
    assert np.hypot(d[:, 1], d[:, 2]).std() == pytest.approx(r["delta_theta_std_deg"], rel=0.02)


def test_bad_covariance_names_the_field() -> None:
    good = {"theta_x": 0.0, "theta_y": 0.0, "theta_z": 0.0}
    with pytest.raises(InvalidInput) as e:
        RUN({"joint": {**good, "covariance": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, "previous": good})
    assert e.value.field == "joint.covariance"
