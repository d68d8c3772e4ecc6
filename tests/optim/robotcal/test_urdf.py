"""The exported URDF read by another library: Pinocchio's URDF loader, its forward
kinematics against caldoe's at 100 poses, to 1e-9 mm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from caldoe.optim.robotcal import export
from caldoe.optim.robotcal.study import model_from


@pytest.mark.parametrize(
    "robot",
    [
        {"preset": "wam"},
        {
            "links": [
                {"convention": "mdh", "alpha_deg": 0.0, "a_mm": 0.0, "d_mm": 300.0},
                {"convention": "mdh", "alpha_deg": -90.0, "a_mm": 50.0, "theta_deg": -90.0},
                {"convention": "skew", "a_mm": 400.0, "beta_deg": 0.3},
                {"convention": "dh", "type": "prismatic", "d_mm": 100.0, "alpha_deg": 90.0},
            ]
        },
    ],
    ids=["wam-dh", "mdh-skew-prismatic"],
)
def test_pinocchio_reads_the_urdf_with_caldoes_kinematics(robot: dict) -> None:
    rng = np.random.default_rng(3)
    model = model_from({"robot": robot, "tools": {"SMR": [10.0, -20.0, 44.0]}}, ["SMR"])
    p = model.nominal.copy()
    for par in model.parameters:  # a calibrated arm: every parameter off its nominal
        p[model.index[par.name]] += rng.normal(0, 0.01 if par.kind == "angle" else 1.0)
    text = export.urdf(model, p)
    pm = pin.buildModelFromXML(text)
    data = pm.createData()
    frame = pm.getFrameId("tool")
    q = rng.uniform(-np.pi, np.pi, (100, model.dof))
    for k, link in enumerate(model.links):
        if link.type == "prismatic":
            q[:, k] = rng.uniform(-200, 200, 100)
    ours = model.points(q, np.zeros(100, int), p)
    for i in range(100):
        qi = np.where([lk.type == "prismatic" for lk in model.links], q[i] / 1000.0, q[i])
        pin.framesForwardKinematics(pm, data, qi)
        theirs = data.oMf[frame].translation * 1000.0
        assert np.abs(theirs - ours[i]).max() < 1e-9, (i, theirs - ours[i])
