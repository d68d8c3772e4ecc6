"""The measured poses' CSV: what it reads, and each refusal naming its line and column."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.robotcal.poses_csv import read_poses, write_poses

HEAD = "pose,q1_deg,q2_rad,X_mm,Y_m,Z_mm"


def test_a_file_reads_with_its_units_comments_bom_and_repeats() -> None:
    text = "\ufeff# tracker AT960\r\n" + HEAD + "\r\nA,90,0.5,1,0.002,3\r\nA,90,0.5,1.1,0.002,3\r\n"
    p = read_poses(text)
    assert p.pose == ("A", "A") and p.target == ("SMR", "SMR") and p.lines == (3, 4)
    assert p.q[0] == pytest.approx([math.pi / 2, 0.5])
    assert p.xyz[0] == pytest.approx([1.0, 2.0, 3.0]) and p.cov is None
    assert read_poses(write_poses(p)).xyz == pytest.approx(p.xyz)


def test_semicolons_with_a_decimal_comma_and_per_point_uncertainty() -> None:
    text = "pose;target;q1_deg;X_mm;Y_mm;Z_mm;sx_mm;sy_mm;sz_mm\nP1;S2;1,5;1;2;3;0,01;0,02;0,03\n"
    p = read_poses(text)
    assert p.q[0, 0] == pytest.approx(math.radians(1.5)) and p.target == ("S2",)
    assert np.diag(p.cov[0]) == pytest.approx([1e-4, 4e-4, 9e-4])


@pytest.mark.parametrize(
    ("text", "field", "phrase"),
    [
        ("pose,q1_grad,X_mm,Y_mm,Z_mm\nA,1,1,2,3\n", "poses_csv.header", "unknown unit 'grad'"),
        ("pose,q1_deg,q3_deg,X_mm,Y_mm,Z_mm\nA,1,1,1,2,3\n", "poses_csv.header", "joint 2"),
        ("pose,q1_deg,X_mm,Y_mm\nA,1,1,2\n", "poses_csv.header", "'Z_mm'"),
        ("q1_deg,X_mm,Y_mm,Z_mm\n1,1,2,3\n", "poses_csv.header", "'pose'"),
        ("pose,q1_deg,X_mm,Y_mm,Z_mm\nA,1,1,2\n", "poses_csv.line2", "too few"),
        ("pose,q1_deg,X_mm,Y_mm,Z_mm\nA,1,1,2,3,4\n", "poses_csv.line2", "too many"),
        ('pose,q1_deg,X_mm,Y_mm,Z_mm\nA,"1,5",1,2,3\n', "poses_csv.line2.q1_deg", "decimal point"),
        ("pose,q1_deg,X_mm,Y_mm,Z_mm\nA,1,x,2,3\n", "poses_csv.line2.X_mm", "not a number"),
        ("pose,q1_deg,X_mm,Y_mm,Z_mm\nA,1,1e300,2,3\n", "poses_csv.line2.X_mm", "beyond"),
        (
            "pose,q1_deg,X_mm,Y_mm,Z_mm,sx_mm,sy_mm,sz_mm\nA,1,1,2,3,0,1,1\n",
            "poses_csv.line2.sx_mm",
            "positive",
        ),
        ("pose,q1_deg,X_mm,Y_mm,Z_mm\n", "poses_csv", "no readings"),
    ],
    ids=[
        "unknown-unit",
        "missing-joint",
        "missing-coordinate",
        "no-pose-column",
        "too-few",
        "too-many",
        "comma-decimal",
        "not-a-number",
        "out-of-bounds",
        "zero-std",
        "no-rows",
    ],
)
def test_a_bad_file_is_refused_naming_line_and_column(text: str, field: str, phrase: str) -> None:
    with pytest.raises(InvalidInput) as exc:
        read_poses(text)
    assert exc.value.field == field and phrase in exc.value.rule, exc.value
