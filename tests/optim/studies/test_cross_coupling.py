"""Cross coupling (thesis 4.7, 5.6.3): the printed readings give the printed factors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from caldoe.optim.catalogue import ANALYSIS_STUDIES
from caldoe.optim.errors import InvalidInput

RUN = ANALYSIS_STUDIES["cross_coupling"].run
EXAMPLE = json.loads(
    (Path(__file__).resolve().parents[3] / "examples" / "cross_coupling.json").read_text()
)


def test_the_thesis_factors_from_its_printed_readings() -> None:
    by = {c["joints"]: c for c in RUN(EXAMPLE)["couplings"]}
    assert by["56"]["sigma"] == pytest.approx(0.1802, abs=5e-5)
    assert by["46"]["sigma"] == pytest.approx(0.0131, abs=5e-5)
    # 5.6.3 prints Delta = 0.141 and sigma_45 = 0.0141, but its own readings differ by
    # 10.073 - 9.934 = 0.139: the factor that follows from them is 0.0139 (an erratum).
    assert by["45"]["delta_deg"] == pytest.approx(0.139, abs=5e-6)
    assert by["45"]["sigma"] == pytest.approx(0.0139, abs=5e-6)
    # "joint 6 encoder may rotate through approximately 65 degrees when joint 5 makes 360"
    assert by["56"]["per_revolution_deg"] == pytest.approx(65, abs=0.5)


def test_counts_and_the_resolution_give_the_same_factor_and_its_uncertainty() -> None:
    s = 0.002
    item = {
        "joint_rotated": 5,
        "joint_read": 6,
        "rotation_deg": 10.0,
        "counts_with": 11.711 / s,
        "counts_without": 9.909 / s,
        "resolution_read_deg": s,
        "resolution_rotated_deg": s,
    }
    (c,) = RUN({"couplings": [item], "coverage": 0.95})["couplings"]
    assert c["sigma"] == pytest.approx(0.1802, rel=1e-9)
    q = s / math.sqrt(12)
    expected = math.sqrt(2 * q**2 + (0.1802 * q) ** 2) / 10.0
    assert c["standard_uncertainty"] == pytest.approx(expected, rel=1e-6)
    assert c["expanded_uncertainty"] == pytest.approx(1.959964 * expected, rel=1e-5)


def test_a_monte_carlo_of_quantized_readings_agrees_with_the_uncertainty() -> None:
    import numpy as np

    rng = np.random.default_rng(0)
    s, n = 0.01, 200_000
    true_with, true_without, theta = 11.7113, 9.9087, 10.0

    # Each reading quantized on an encoder grid of unknown (uniform) phase; the rotation too.
    def q(x: float) -> np.ndarray:
        phase = rng.uniform(0.0, s, n)
        return s * np.round((x + phase) / s) - phase

    sig = (q(true_with) - q(true_without)) / q(theta)
    (c,) = RUN(
        {
            "couplings": [
                {
                    "joint_rotated": 5,
                    "joint_read": 6,
                    "rotation_deg": theta,
                    "reading_with_deg": true_with,
                    "reading_without_deg": true_without,
                    "resolution_read_deg": s,
                    "resolution_rotated_deg": s,
                }
            ]
        }
    )["couplings"]
    assert sig.std() == pytest.approx(c["standard_uncertainty"], rel=0.03)


@pytest.mark.parametrize(
    ("item", "field"),
    [
        ({"joint_rotated": 5, "joint_read": 5, "rotation_deg": 10}, "couplings.0.joint_read"),
        ({"joint_rotated": 5, "joint_read": 6, "rotation_deg": 0}, "couplings.0.rotation_deg"),
        (
            {
                "joint_rotated": 5,
                "joint_read": 6,
                "rotation_deg": 1,
                "counts_with": 3,
                "counts_without": 1,
            },
            "couplings.0.resolution_read_deg",
        ),
        ({"joint_rotated": 5, "joint_read": 6, "rotation_deg": 1}, "couplings.0"),
        # the keyed fuzzer's case: one count given, the other left out (a 500 once)
        (
            {
                "joint_rotated": 2,
                "joint_read": 1,
                "rotation_deg": 1.0,
                "counts_with": 0.0,
                "reading_with_deg": 0.0,
                "reading_without_deg": 0.0,
                "resolution_read_deg": 1.0,
            },
            "couplings.0.counts_without",
        ),
    ],
)
def test_bad_items_name_the_field(item: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InvalidInput) as e:
        RUN({"couplings": [item]})
    assert e.value.field == field


def test_the_compensation_check_of_4_7_2_against_a_hand_computation() -> None:
    """sigma_56 = 0.1802 from 5.6.3's readings; joints 5 and 6 then turn together by 20 and
    15 degrees: the 6 encoder should read 15 + 0.1802 x 20 = 18.604 degrees."""
    from caldoe.optim.catalogue import ANALYSIS_STUDIES

    run = ANALYSIS_STUDIES["cross_coupling"].run
    measured = {
        "joint_rotated": 5,
        "joint_read": 6,
        "rotation_deg": 10,
        "reading_with_deg": 11.711,
        "reading_without_deg": 9.909,
        "resolution_read_deg": 0.002,
        "resolution_rotated_deg": 0.002,
    }
    check = {
        "joint_rotated": 5,
        "joint_read": 6,
        "rotation_deg": 20,
        "rotation_read_deg": 15,
        "reading_deg": 18.650,
        "resolution_read_deg": 0.002,
    }
    r = run({"study": "cross_coupling", "couplings": [measured], "compensation_checks": [check]})
    (c,) = r["compensation_checks"]
    assert c["predicted_reading_deg"] == pytest.approx(18.604, abs=1e-12)
    assert c["correction_deg"] == pytest.approx(0.046, abs=1e-12)
    q = 0.002 / 12**0.5
    u_sigma = (2 * q**2 + (0.1802 * q) ** 2) ** 0.5 / 10
    assert c["standard_uncertainty"] == pytest.approx((q**2 + (u_sigma * 20) ** 2) ** 0.5, rel=1e-9)
    assert c["significant"] is True  # 0.046 deg is far beyond the encoders' resolution
    with pytest.raises(InvalidInput) as e:
        run({"study": "cross_coupling", "compensation_checks": [{**check, "joint_read": 4}]})
    assert e.value.field == "compensation_checks.0.sigma"
