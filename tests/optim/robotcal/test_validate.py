"""Validation's figures against their definitions: ISO 9283 AP and RP of repeated poses,
ISO 14253-1 decisions at an upper limit, folds that keep a pose's readings together."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.robotcal import validate


def test_iso9283_pose_accuracy_and_repeatability_by_hand() -> None:
    # pose A attained three times about its commanded point (0, 0, 0)
    measured = np.array([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0], [2.0, 3.0, 0.0], [9.0, 9.0, 9.0]])
    model = np.zeros((4, 3))
    out = validate.iso9283(("A", "A", "A", "B"), ("S",) * 4, measured, model)
    (a,) = out  # B is measured once: no AP or RP
    bar = measured[:3].mean(axis=0)  # (2, 1, 0)
    assert a["AP_mm"] == pytest.approx(np.linalg.norm(bar))
    length = np.linalg.norm(measured[:3] - bar, axis=1)
    s_l = np.sqrt(((length - length.mean()) ** 2).sum() / 2)
    assert a["RP_mm"] == pytest.approx(length.mean() + 3 * s_l) and a["repeats"] == 3


@pytest.mark.parametrize(
    ("error", "u", "verdict"),
    [
        (0.5, 0.1, "conforms"),
        (1.5, 0.1, "does not conform"),
        (0.95, 0.1, "inconclusive"),
        (1.05, 0.1, "inconclusive"),
    ],
)
def test_iso14253_decisions_at_an_upper_limit(error: float, u: float, verdict: str) -> None:
    e = np.array([[error, 0.0, 0.0]])
    cov_model = np.eye(3)[None] * (u**2 / 2)
    cov_meas = np.eye(3)[None] * (u**2 / 2)
    out = validate.conformity(e, cov_model, cov_meas, tolerance=1.0, k=2.0)
    assert out["per_pose"][0]["U_mm"] == pytest.approx(0.2)
    assert out["per_pose"][0]["verdict"] == verdict and out["statement"] == verdict


def test_the_set_fails_when_one_pose_fails_and_is_inconclusive_short_of_that() -> None:
    cov = np.zeros((3, 3, 3)) + np.eye(3) * 1e-4
    e = np.array([[0.2, 0, 0], [0.99, 0, 0], [0.3, 0, 0]])
    assert validate.conformity(e, cov, cov, 1.0)["statement"] == "inconclusive"
    e[2, 0] = 2.0
    assert validate.conformity(e, cov, cov, 1.0)["statement"] == "does not conform"


def test_folds_keep_the_readings_of_a_pose_together() -> None:
    poses = ("a", "a", "b", "c", "c", "c", "d", "e")
    folds = validate.kfold_assignment(poses, 3, seed=1)
    for name in set(poses):
        assert len({f for p, f in zip(poses, folds) if p == name}) == 1
    assert set(folds) == {0, 1, 2}
