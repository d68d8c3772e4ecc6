"""Eq. 6.1: joint readings corrected for the running errors, alone and in identification."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from caldoe.optim.calibration.inputs import model_from
from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification.correction import correct, readings_for, running_errors

RUN = ANALYSIS_STUDIES["joint_correction"].run
IDENTIFY = ANALYSIS_STUDIES["identification"].run
EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
FACTORS = [
    {"K_t": 0.001, "K_jc": 0.002, "K_b": 0.0005, "K_sigma": 0.01},
    {"K_t": 0.003},
]


def test_eq_6_1_against_a_hand_computation() -> None:
    std = [{"K_t": 1e-4, "K_sigma": 1e-3}, {"K_jc": 2e-4}]
    r = RUN(
        {
            "study": "joint_correction",
            "readings": [[10.0, 20.0]],
            "running_errors": {"factors": FACTORS, "std": std},
            "reading_std_deg": [0.01, 0.02],
        }
    )
    # theta1 = 10 (1 + 0.001 + 0.002 + 0.0005) + 20 x 0.01; theta2 = 20 (1 + 0.003)
    assert r["corrected"][0] == pytest.approx([10.235, 20.06], rel=1e-12)
    u1 = np.sqrt((10 * 1e-4) ** 2 + (20 * 1e-3) ** 2 + (1.0035 * 0.01) ** 2 + (0.01 * 0.02) ** 2)
    u2 = np.sqrt((20 * 2e-4) ** 2 + (1.003 * 0.02) ** 2)
    assert r["std"][0] == pytest.approx([u1, u2], rel=1e-12)


def test_the_readings_of_true_angles_correct_back_to_them() -> None:
    errors = running_errors([*FACTORS[:1] * 5, {"K_t": 0.002}], None)
    truth = np.random.default_rng(0).uniform(-3, 3, (50, 6))
    back, _ = correct(readings_for(truth, errors), errors)
    assert np.allclose(back, truth, rtol=0, atol=1e-13)


def test_identification_of_readings_with_running_errors_needs_the_correction() -> None:
    req = json.loads((EXAMPLES / "identification.json").read_text())
    model = model_from(req)
    factors = [{"K_t": 0.002, "K_jc": 0.001, "K_sigma": 0.003}] * 5 + [{"K_b": 0.001}]
    errors = running_errors(factors, None)
    true_joints = np.radians(np.asarray(req["poses"], dtype=float))
    points = model.positions(true_joints)  # the nominal robot at its true angles
    shown = np.degrees(readings_for(true_joints, errors))  # what the controller reads
    base = {**req, "poses": shown.tolist(), "measured": points.tolist()}
    raw = IDENTIFY(base)
    fixed = IDENTIFY({**base, "running_errors": {"factors": factors}})
    assert fixed["residual_rms_mm"] < 1e-8 < raw["residual_rms_mm"]
    values = {p["name"]: p["value"] for p in fixed["parameters"]}
    nominal = {p["name"]: p["nominal"] for p in fixed["parameters"]}
    assert all(values[k] == pytest.approx(nominal[k], abs=1e-6) for k in values)
    off = max(abs(p["value"] - p["nominal"]) for p in raw["parameters"])
    assert off > 0.1  # uncorrected, the running errors land in the parameters


def test_a_coupling_on_the_last_joint_is_refused() -> None:
    with pytest.raises(InvalidInput) as e:
        RUN(
            {
                "study": "joint_correction",
                "readings": [[1.0, 2.0]],
                "running_errors": {"factors": [{}, {"K_sigma": 0.1}]},
            }
        )
    assert e.value.field == "running_errors.factors.1.K_sigma"
