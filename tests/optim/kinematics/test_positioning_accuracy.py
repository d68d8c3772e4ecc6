"""Seed 002's examples through the positioning_accuracy study (plain data in and out)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput

RUN = ANALYSIS_STUDIES["positioning_accuracy"].run
SIGMA_DEG = math.degrees(0.01)  # seed 002 eq. (14): 0.01 rad


def _angle(axis: list[float]) -> float:
    a = abs(math.degrees(math.atan2(axis[1], axis[0]))) % 180.0
    return min(a, 180.0 - a)


def _planar(theta2: float, **kw: object) -> dict:  # type: ignore[type-arg]
    return RUN(
        {
            "robot": "planar_2r",
            "joints": [0.0, theta2],
            "joint_std": [SIGMA_DEG] * 2,
            "probability": 0.683,
            "chi2_quantile": 2.26,
            "kappa": 1.43,
            **kw,
        }
    )


@pytest.mark.parametrize(
    ("theta2", "angle_min", "analytic", "polygon"),
    [
        (90.0, 31 + 43 / 60, (24.32, 9.29), (26.41, 10.09)),
        (135.0, 27 + 22 / 60, (16.13, 9.91), (17.51, 10.75)),
        (45.0, 62 + 37 / 60, (31.17, 5.13), (33.83, 5.57)),
    ],
)
def test_planar_examples(theta2: float, angle_min: float, analytic, polygon) -> None:  # type: ignore[no-untyped-def]
    """Examples 1-3 of seed 002.  The analytic radii of examples 2 and 3 are the ones that
    follow from the paper's own ellipse equations (it prints 17.49/10.72 and 30.56/5.04)."""
    r = _planar(theta2)
    assert r["ellipsoid"]["quantile"] == 2.26 and r["zonotope_ellipsoid"]["kappa"] == 1.43
    np.testing.assert_allclose(r["ellipsoid"]["radii"], analytic, atol=0.006)
    # within one unit of the last printed digit: the paper truncates some radii, rounds others
    np.testing.assert_allclose(r["zonotope_ellipsoid"]["radii"], polygon, atol=0.011)
    for region in ("ellipsoid", "zonotope_ellipsoid"):
        assert _angle(r[region]["axes"][0]) == pytest.approx(angle_min, abs=1.0 / 60)
    assert r["covariance"]["names"] == ["x", "y"]


def test_example_3_erratum() -> None:
    """Seed 002 writes example 3's ellipse as x^2 + xy + 0.293 y^2 = 32.00; with its own
    covariance and lambda^2 = 2.26 the right-hand side is 33.10."""
    cov = np.array(_planar(45.0)["covariance"]["matrix"])
    inv = np.linalg.inv(cov)
    assert inv[0, 1] / inv[0, 0] * 2 == pytest.approx(1.0, abs=1e-3)
    assert inv[1, 1] / inv[0, 0] == pytest.approx(0.293, abs=1e-3)
    assert 2.26 / inv[0, 0] == pytest.approx(33.10, abs=0.01)


def test_spatial_arm() -> None:
    r = RUN(
        {
            "robot": "spatial_3r",
            "link_length_mm": 1000,
            "joints": [0.0, 0.0, 90.0],
            "joint_std": [SIGMA_DEG] * 3,
            "probability": 0.683,
            "chi2_quantile": 3.5,
            "kappa": 1.525,
        }
    )
    np.testing.assert_allclose(
        sorted(r["ellipsoid"]["radii"], reverse=True), [30.27, 18.71, 11.56], atol=0.006
    )
    np.testing.assert_allclose(r["zonotope_ellipsoid"]["radii"], [31.11, 19.22, 11.88], atol=0.006)
    assert _angle(r["ellipsoid"]["axes"][0]) == pytest.approx(31 + 43 / 60, abs=1.0 / 60)


def test_exact_quantiles_by_default_and_monte_carlo() -> None:
    r = RUN(
        {
            "robot": "planar_2r",
            "joints": [0.0, 90.0],
            "joint_std": [SIGMA_DEG] * 2,
            "probability": 0.683,
            "monte_carlo": {"samples": 50_000, "seed": 0},
        }
    )
    assert r["ellipsoid"]["quantile"] == pytest.approx(2.2977, abs=1e-4)
    assert r["zonotope_ellipsoid"]["kappa"] == pytest.approx(math.sqrt(3 * 0.683), rel=1e-12)
    mc = r["monte_carlo"]
    np.testing.assert_allclose(mc["std_ratio"], 1.0, atol=0.02)
    assert mc["coverage"] == pytest.approx(0.683, abs=0.01)


def test_a_robot_given_by_links_and_many_joints() -> None:
    links = [
        {"type": "revolute", "convention": "dh", "a": 300.0, "alpha": 90.0},
        {"convention": "craig", "a": 400.0},
        {"convention": "skew", "a": 300.0, "gamma": 0.1},
        {"type": "prismatic", "convention": "dh", "alpha": -90.0},
        {"convention": "dh", "a": 100.0},
    ]
    r = RUN(
        {
            "robot": {"links": links},
            "joints": [10, 20, 30, 50, 40],
            "joint_std": [0.01, 0.01, 0.01, 0.05, 0.01],
            "probability": 0.9,
        }
    )
    assert len(r["ellipsoid"]["radii"]) == 3 and r["robot"] == "custom"
    assert r["zonotope_ellipsoid"]["radii"][0] > 0


@pytest.mark.parametrize(
    ("request_", "field"),
    [
        ({"robot": "planar_2r", "joints": [0.0], "joint_std": [1, 1]}, "joints"),
        ({"robot": "planar_2r", "joints": [0, 0], "joint_std": [1]}, "joint_std"),
        ({"robot": "delta", "joints": [0, 0], "joint_std": [1, 1]}, "robot"),
        (
            {
                "robot": {"links": [{"type": "ball", "convention": "dh"}]},
                "joints": [0],
                "joint_std": [1],
            },
            "robot.links.0.type",
        ),
        (
            {"robot": {"links": [{"a": 100.0}]}, "joints": [0], "joint_std": [1]},
            "robot.links.0.convention",
        ),
        (
            {"robot": {"links": [{"convention": "modified"}]}, "joints": [0], "joint_std": [1]},
            "robot.links.0.convention",
        ),
        (
            {
                "robot": {"links": [{"convention": "dh", "gamma": 0.5}]},
                "joints": [0],
                "joint_std": [1],
            },
            "robot.links.0.gamma",
        ),
    ],
)
def test_bad_requests_name_the_field(request_: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as info:
        RUN(request_)
    assert info.value.field == field
