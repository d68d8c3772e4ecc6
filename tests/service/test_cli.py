"""The caldoe command line: analyze and optimize request files."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from service.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(
    capsys: pytest.CaptureFixture[str],
    *args: str,
    stdin: str | None = None,
    monkeypatch: pytest.MonkeyPatch | None = None,
) -> tuple[int, str, str]:
    if stdin is not None and monkeypatch is not None:
        monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_optimize_the_thesis_example(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "optimize", str(EXAMPLES / "precalibration.json"))
    assert code == 0
    r = json.loads(out)
    assert r["status"] == "optimal" and r["solver"]["status"] == "optimal"
    assert r["objective_value"] <= r["initial_objective_value"]
    for name, (lo, hi) in r["bounds"].items():
        assert lo - 1e-6 <= r["setup"][name] <= hi + 1e-6
    est = r["estimates"]["gamma1"]
    assert est["unit"] == "deg" and est["contributions"]
    assert {"initial", "active_constraints", "solver", "covariance"} <= set(r)
    assert r["solver"]["successful_starts"] == len(r["solver"]["starts"])


def test_analyze_point_with_nested_precalibration(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "analyze", str(EXAMPLES / "point.json"))
    assert code == 0
    r = json.loads(out)
    assert set(r["estimates"]) == {"X", "Y", "Z"}
    assert r["ellipsoid"]["coverage"] == 0.95 and len(r["ellipsoid"]["radii"]) == 3
    assert len(r["zonotope_ellipsoid"]["axes"]) == 3
    assert r["monte_carlo"]["samples"] == 20000
    assert r["precalibration"]["study"] == "precalibration"
    assert r["inputs_origin"] == "precalibration"


def test_analyze_point_with_a_given_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "analyze", str(EXAMPLES / "point_baseline.json"))
    assert code == 0
    assert json.loads(out)["inputs_origin"] == "baseline"


def test_table_format(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "optimize", str(EXAMPLES / "precalibration.json"), "--format", "table"
    )
    assert code == 0
    assert "design status optimal" in out and "gamma1" in out and "active constraint" in out
    code, out, _ = run(capsys, "analyze", str(EXAMPLES / "point.json"), "--format", "table")
    assert code == 0 and "ellipsoid" in out


def test_standard_input(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, out, _ = run(
        capsys, "analyze", "-", stdin='{"study": "precalibration"}', monkeypatch=monkeypatch
    )
    assert code == 0
    assert json.loads(out)["setup"]["L"] == 1610.0  # the thesis lab's default


def test_infeasible_lab_is_an_answer(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    req = {"study": "precalibration", "lab": {"min_focus_distance_mm": 4500}}
    code, out, _ = run(capsys, "optimize", "-", stdin=json.dumps(req), monkeypatch=monkeypatch)
    assert code == 0
    r = json.loads(out)
    assert r["status"] == "infeasible"
    assert {v["name"] for v in r["violated_constraints"]} == {"focus_Y1", "focus_Y2"}


BAD = [
    ('{"study": "precalibration", "setup": {"L": NaN}}', "setup.L", "finite"),
    ('{"study": "precalibration", "setup": {"L": Infinity}}', "setup.L", "finite"),
    (
        '{"study": "precalibration", "instrument": {"azimuth_resolution_arcsec": -3}}',
        "instrument.azimuth_resolution_arcsec",
        "greater than or equal to 0",
    ),
    ('{"study": "precalibration", "bounds": {"L": [3000, 500]}}', "bounds", "exceeds"),
    ('{"study": "precalibration", "setup": {"r1": 2000}}', "setup.r1", "smaller than R"),
    (
        '{"study": "precalibration", "setup": {"L": 600, "Y1": 1500, "Y2": 2500}}',
        "setup.L",
        "|Y1 - Y2|",
    ),
    (
        '{"study": "point", "setup": {"Y": -100}, "baseline": {"L": 1600, "covariance": '
        "[[1,0,0],[0,1,0],[0,0,1]]}}",
        "setup.Y",
        "in front",
    ),
    (
        '{"study": "point", "precalibration": {"study": "precalibration", "setup": {"r1": 5000}}}',
        "precalibration.setup.r1",
        "smaller than R",
    ),
    ('{"study": "precalibration", "colour": "red"}', "colour", "Extra inputs"),
    ('{"study": "triangulate"}', "study", "unknown study"),
    ('{"study": "precalibration", "setup": {"L": "long"}}', "setup.L", "number"),
    ('{"study": "precalibration", "objective": {"weights": {"X": 1}}}', "objective", "unknown"),
    ('{"study": "point"}', "request", "exactly one"),
    ("[1, 2]", "request", "JSON object"),
    ('{"study": ', "body", "malformed JSON"),
]


@pytest.mark.parametrize(("body", "field", "words"), BAD)
@pytest.mark.parametrize("command", ["analyze", "optimize"])
def test_bad_input_exits_2_naming_the_field(
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    command: str,
    body: str,
    field: str,
    words: str,
) -> None:
    code, out, err = run(capsys, command, "-", stdin=body, monkeypatch=monkeypatch)
    assert code == 2
    assert out == ""
    assert f"caldoe: {field}" in err
    assert words in err


def test_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "analyze", str(tmp_path / "none.json"))
    assert code == 2 and "cannot read" in err
