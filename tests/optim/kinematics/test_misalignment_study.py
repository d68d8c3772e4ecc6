"""The misalignment study: seed 003 IV.A through plain data, and its workspace maximum."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from optim.errors import InvalidInput
from optim.kinematics import error_matrix, preset
from optim.studies import ANALYSIS_STUDIES

RUN = ANALYSIS_STUDIES["misalignment"].run
A2, A3 = 457.2, 431.8


def test_closed_form_through_the_study_and_the_ranking() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-180, 180, 3)
        r = RUN(
            {
                "robot": "kermack_3dof",
                "joints": list(q),
                "misalignments": {"theta2": 0.01, "alpha2": 0.02},
            }
        )
        c3 = math.cos(math.radians(q[2]))
        s3 = math.sin(math.radians(q[2]))
        shares = {s["parameter"]: s["position_error"] for s in r["shares"]}
        assert shares["theta2"] == pytest.approx(
            math.sqrt(A2**2 + A3**2 + 2 * A2 * A3 * c3) * math.radians(0.01), rel=1e-9
        )
        assert shares["alpha2"] == pytest.approx(
            abs(A3 * s3) * math.radians(0.02), rel=1e-9, abs=1e-12
        )
        values = [s["position_error"] for s in r["shares"]]
        assert values == sorted(values, reverse=True)


def test_workspace_maximum_beats_a_dense_grid() -> None:
    mis = {"theta2": 0.01, "a2": 0.1, "alpha2": 0.01}
    r = RUN(
        {
            "robot": "kermack_3dof",
            "joints": [0, 0, 0],
            "misalignments": mis,
            "workspace_maximum": {"starts": 8},
        }
    )
    wm = r["workspace_maximum"]
    assert wm["status"] == "optimal" and wm["converged"] >= 1
    robot = preset("kermack_3dof")
    dp = np.zeros(15)
    dp[5], dp[7], dp[8] = math.radians(0.01), 0.1, math.radians(0.01)
    grid = np.radians(np.linspace(-180, 180, 25))
    best = max(
        error_matrix(robot, [a, b, c], dp).position_norm
        for a, b, c in itertools.product(grid[::6], grid, grid)
    )
    assert wm["position_error_norm"] >= best * (1 - 1e-9)
    at = error_matrix(robot, np.radians(wm["joints"]), dp).position_norm
    assert at == pytest.approx(wm["position_error_norm"], rel=1e-9)


@pytest.mark.parametrize(
    ("request_", "field"),
    [
        ({"robot": "kermack_3dof", "joints": [0, 0, 0], "misalignments": {}}, "misalignments"),
        (
            {"robot": "kermack_3dof", "joints": [0, 0, 0], "misalignments": {"theta9": 1}},
            "misalignments.theta9",
        ),
        ({"robot": "kermack_3dof", "joints": [0, 0], "misalignments": {"a2": 1}}, "joints"),
        (
            {
                "robot": "kermack_3dof",
                "joints": [0, 0, 0],
                "misalignments": {"a2": 1},
                "workspace_maximum": {"joint_limits": [[10, -10]] * 3},
            },
            "workspace_maximum.joint_limits",
        ),
    ],
)
def test_bad_requests_name_the_field(request_: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as info:
        RUN(request_)
    assert info.value.field == field
