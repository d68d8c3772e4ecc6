"""The misalignment study: seed 003 IV.A through plain data, and its workspace maximum."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest

from caldoe.optim import budget
from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput, TimeLimitReached
from caldoe.optim.kinematics import error_matrix, preset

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


@pytest.mark.parametrize("convention", ["dh", "skew"])
def test_a_skew_error_moves_a_standard_link_as_it_moves_a_skew_link(convention: str) -> None:
    """Issue 16 defect 2: a gamma error on a 'dh' link was dropped (E = 0).  Rot(y, gamma1)
    after link 1 tilts link 2 (200 mm at theta2 = 20 deg) out of the plane: the hand drops
    by a2 cos(theta2) gamma1."""
    r = RUN(
        {
            "robot": {
                "links": [
                    {"convention": convention, "a": 300},
                    {"convention": convention, "a": 200},
                ]
            },
            "joints": [10, 20],
            "misalignments": {"gamma1": 0.01},
        }
    )
    dz = -200.0 * math.cos(math.radians(20.0)) * math.radians(0.01)
    np.testing.assert_allclose(r["position_error"], [0.0, 0.0, dz], atol=1e-12)
    assert dz == pytest.approx(-0.0328015, abs=1e-7)


def test_seed_003_xi_crosses_zero_where_x3_passes_through_the_arms_plane() -> None:
    """Issue 16 defect 6, seed 003 Fig. IV.3-IV.4: with alpha2 = gamma2 = theta2 = 1 deg on
    the Kermack arm, xi (x3 out of the arm's vertical plane, E_21 at theta1 = 0) is
    (C3 - S3) * 1 deg, from the seed's E_21 = dgamma2 C3 - dalpha2 S3 (theta2's error turns
    x3 within the plane).  Along a line in the x-z plane it changes sign once, where theta3
    passes 45 deg; the tool's rotation |w| stays sqrt(3) * 1 deg, which is what was reported
    as xi before."""
    mis = {"alpha2": 1.0, "gamma2": 1.0, "theta2": 1.0}
    r = RUN(
        {
            "robot": "kermack_3dof",
            "joints": [0, 30, 20],
            "misalignments": mis,
            "path": {"end_joints": [0, 5, 80], "samples": 21},
        }
    )
    xs, t3 = [], []
    for smp in r["path"]["samples"]:
        q3 = math.radians(smp["joints"][2])
        assert smp["xi_deg"] == pytest.approx(math.cos(q3) - math.sin(q3), abs=1e-3)
        assert smp["rotation_error_deg"] == pytest.approx(math.sqrt(3.0), rel=1e-9)
        xs.append(smp["xi_deg"])
        t3.append(smp["joints"][2])
    signs = np.sign(xs)
    (cross,) = np.flatnonzero(signs[1:] != signs[:-1])  # one crossing
    assert t3[cross] < 45.0 < t3[cross + 1]
    # at a single pose off the x-z plane it is the same angle, in the arm's own plane
    at = RUN({"robot": "kermack_3dof", "joints": [35, 10, 30], "misalignments": mis})
    c3, s3 = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert at["xi_deg"] == pytest.approx(c3 - s3, abs=1e-3)
    # undefined where x3 lies along the base z axis (theta2 + theta3 = 90 deg)
    up = RUN({"robot": "kermack_3dof", "joints": [0, 0, 90], "misalignments": mis})
    assert up["xi_deg"] is None


def test_path_follows_the_line_with_the_shifted_cosine_history() -> None:
    """Seed 003 Fig. III.5-III.6 and IV.A: along a straight line the closed forms hold at
    every sample, the commanded tool stays on the line, and s = (1 - cos(pi t)) / 2."""
    robot = preset("kermack_3dof")
    start, end = [20.0, 30.0, -70.0], [70.0, 10.0, -40.0]
    r = RUN(
        {
            "robot": "kermack_3dof",
            "joints": start,
            "misalignments": {"theta2": 0.01},
            "path": {"end_joints": end, "samples": 31},
        }
    )
    path = r["path"]
    assert path["unsolved"] == 0 and len(path["samples"]) == 31
    p0 = robot.fk(np.radians(start))[:3, 3]
    p1 = robot.fk(np.radians(end))[:3, 3]
    worst = 0.0
    for sample in path["samples"]:
        t, s = sample["time"], sample["s"]
        assert s == pytest.approx((1 - math.cos(math.pi * t)) / 2, abs=1e-15)
        q = np.radians(sample["joints"])
        assert robot.fk(q)[:3, 3] == pytest.approx(p0 + s * (p1 - p0), abs=1e-9)
        c3 = math.cos(q[2])
        expected = math.sqrt(A2**2 + A3**2 + 2 * A2 * A3 * c3) * math.radians(0.01)
        assert sample["position_error_norm"] == pytest.approx(expected, rel=1e-9)
        worst = max(worst, expected)
    assert path["maximum"]["position_error_norm"] == pytest.approx(worst, rel=1e-12)
    assert path["shares"][0]["position_error"] == pytest.approx(worst, rel=1e-12)
    # Equal time steps give unequal path steps: slow at both ends, fastest in the middle.
    steps = np.diff([s["s"] for s in path["samples"]])
    assert steps[0] < steps[15] > steps[-1]


@pytest.mark.parametrize(
    ("robot", "start", "end"),
    [
        ("kermack_3dof", [10, 20, 30], [60, 10, 60]),  # iterative IK, sample by sample
        ("puma560_thesis", [10, -80, 100, 10, 30, 0], [40, -70, 95, -20, 50, 30]),  # closed form
    ],
)
def test_a_long_path_stops_at_the_time_limit_naming_its_samples(
    robot: str, start: list[float], end: list[float]
) -> None:
    """A 10,001-sample path took seconds with no deadline check, so the service had to
    kill its worker (CI: the answer came 2 s past a 4 s limit).  Now the request stops
    within a sample of its limit, naming ``path.samples``."""
    body = {
        "robot": robot,
        "joints": start,
        "misalignments": {"theta2": 0.01},
        "path": {"end_joints": end, "samples": 10_001},
    }
    t0 = time.monotonic()
    with budget.time_limit(0.05), pytest.raises(TimeLimitReached) as err:
        RUN(body)
    assert err.value.field == "path.samples"
    assert time.monotonic() - t0 < 1.0


def test_path_on_the_puma_keeps_the_configuration() -> None:
    start = [10.0, -80.0, 100.0, 10.0, 30.0, 0.0]
    end = [40.0, -70.0, 95.0, -20.0, 50.0, 30.0]
    r = RUN(
        {
            "robot": "puma560_thesis",
            "joints": start,
            "misalignments": {"alpha3": 0.1, "gamma2": 0.05, "d4": 0.2},
            "path": {"end_joints": end, "samples": 11},
        }
    )
    path = r["path"]
    assert path["unsolved"] == 0
    assert path["samples"][0]["joints"] == pytest.approx(start, abs=1e-9)
    assert path["samples"][-1]["joints"] == pytest.approx(end, abs=1e-9)
    assert path["configuration"] == {"arm": 1, "elbow": -1, "wrist": 1}  # elbow below S-W
    assert not path["end_in_other_configuration"]
    # An end pose in another configuration is reached in the start's one, and said so.
    other = RUN(
        {
            "robot": "puma560_thesis",
            "joints": start,
            "misalignments": {"alpha3": 0.1},
            "path": {"end_joints": [40.0, -60.0, 80.0, -20.0, 50.0, 30.0], "samples": 3},
        }
    )["path"]
    assert other["end_in_other_configuration"] and other["unsolved"] == 0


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
