"""A network's readings from a CSV file as spreadsheets and instruments write it, and
every refusal naming the file's line and column."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks import study
from caldoe.optim.networks.observations_csv import read_csv, read_observations

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
CSV = (EXAMPLES / "network_adjust.csv").read_text()
HEADER_LINE = 4  # three comment lines above it


def _body(csv: str) -> dict:  # type: ignore[type-arg]
    return {**json.loads((EXAMPLES / "network_adjust.json").read_text()), "observations_csv": csv}


def _with_cell(line: int, column: int, value: str) -> str:
    """The example with one cell of a 1-based file line replaced."""
    lines = CSV.splitlines()
    cells = lines[line - 1].split(",")
    cells[column] = value
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _refusal(csv: str) -> InvalidInput:
    with pytest.raises(InvalidInput) as info:
        study.run(_body(csv))
    return info.value


def _variance_factor(csv: str) -> float:
    return float(study.run(_body(csv))["global_test"]["variance_factor"])


@pytest.mark.parametrize(
    ("variant", "how"),
    [
        ("BOM", lambda t: "\ufeff" + t),
        ("CRLF", lambda t: t.replace("\n", "\r\n")),
        ("CR only", lambda t: t.replace("\n", "\r")),
        ("semicolons", lambda t: t.replace(",", ";")),
        ("tabs", lambda t: t.replace(",", "\t")),
        ("semicolons and decimal commas", lambda t: t.replace(",", ";").replace(".", ",")),
    ],
)
def test_a_spreadsheets_variants_read_the_same_readings(variant: str, how) -> None:  # type: ignore[no-untyped-def]
    plain = [(o.station, o.target, o.kind, o.value) for o in read_observations(CSV)]
    other = [(o.station, o.target, o.kind, o.value) for o in read_observations(how(CSV))]
    assert other == plain, variant


@pytest.mark.parametrize(
    ("csv", "loc", "phrases"),
    [
        (_with_cell(7, 3, "1_0"), "observations_csv.line7.hz_deg", ["line 7", "'1_0'", "'_'"]),
        (_with_cell(7, 3, "abc"), "observations_csv.line7.hz_deg", ["line 7", "not a number"]),
        (_with_cell(7, 3, "1e300"), "observations_csv.line7.hz_deg", ["beyond", "1e+06"]),
        (_with_cell(8, 4, "-1e15"), "observations_csv.line8.v_deg", ["beyond"]),
        (_with_cell(9, 5, "-5000"), "observations_csv.line9.d_mm", ["must be positive"]),
        (_with_cell(9, 5, "nan"), "observations_csv.line9.d_mm", ["not a number"]),
        (_with_cell(6, 3, "341,344"), "observations_csv.line6", ["7 fields", "decimal comma"]),
        (_with_cell(6, 2, ""), "observations_csv.line6.face", ["line 6", "1 or 2"]),
        (
            "\n".join(CSV.splitlines()[:6] + ["S1,T2,1,314.89"] + CSV.splitlines()[7:]),
            "observations_csv.line7",
            ["4 fields", "header (line 4) has 6"],
        ),
        (
            CSV.replace("hz_deg,v_deg,d_mm", "hz_deg,v_deg,d_mm,hz_gon").replace("\nS", ",1\nS"),
            "observations_csv.header",
            ["'hz_deg' and 'hz_gon' both give the hz reading"],
        ),
        (
            CSV.replace("hz_deg,v_deg,d_mm", "hz_grad,v_deg,d_mm"),
            "observations_csv.header",
            ["unknown unit 'grad'"],
        ),
        (
            CSV.replace("hz_deg,v_deg,d_mm", "hz_deg,d_mm,q_deg"),
            "observations_csv.header",
            ["unknown column 'q_deg'"],
        ),
        (
            CSV.replace("station,target,face", "station,target,side"),
            "observations_csv.header",
            ["'face' is missing"],
        ),
        (
            "\n".join(
                ",".join(c for i, c in enumerate(line.split(",")) if i != 4)
                if not line.startswith("#")
                else line
                for line in CSV.splitlines()
            ),
            "observations_csv.header",
            ["no zenith-angle column"],
        ),
        (CSV.replace("S2,T7,1", "S9,T7,1"), "observations_csv.line", ["unknown station 'S9'"]),
        ("# only a comment\n\n", "observations_csv", ["no header"]),
        (_with_cell(7, 3, "x" * 200_000), "observations_csv.line7", ["characters long"]),
        (_with_cell(7, 1, '"T2'), "observations_csv.line7", []),
    ],
    ids=[
        "underscore",
        "word",
        "hz-1e300",
        "v-1e15",
        "negative-d",
        "nan",
        "comma-decimal",
        "no-face",
        "too-few-fields",
        "two-hz-columns",
        "unknown-unit",
        "unknown-column",
        "no-face-column",
        "no-v-column",
        "unknown-station",
        "empty",
        "long-field",
        "open-quote",
    ],
)
def test_each_refusal_names_the_line_and_the_column(csv: str, loc: str, phrases: list[str]) -> None:
    err = _refusal(csv)
    assert err.field.startswith(loc), (err.field, err.rule)
    for phrase in phrases:
        assert phrase in err.rule, err.rule


def test_an_unknown_station_is_named_by_its_line_in_the_file() -> None:
    lines = CSV.splitlines()
    n = next(i for i, line in enumerate(lines, 1) if line.startswith("S2,T7,1"))
    err = _refusal(CSV.replace("S2,T7,1", "S9,T7,1"))
    assert err.field == f"observations_csv.line{n}.station" and f"line {n}:" in err.rule


@pytest.mark.parametrize(
    ("given", "wrong", "likely"),
    [
        ("d_mm", "d_m", None),
        ("hz_deg", "hz_gon", "hz_deg"),
        ("v_deg", "v_gon", "v_deg"),
        ("v_deg", "v_rad", None),
    ],
)
def test_readings_in_another_unit_than_the_header_says_are_refused(
    given: str, wrong: str, likely: str | None
) -> None:
    err = _refusal(CSV.replace(given, wrong))
    if likely is None:  # beyond the bound in that unit: the refusal hints the unit
        assert "is the column in" in err.rule or "Name the column" in err.rule, err.rule
    else:
        assert err.field == "observations_csv.header"
        assert f"Name the column {likely}" in err.rule, err.rule


def test_distances_a_thousand_times_off_in_a_small_lab_are_refused_naming_the_unit() -> None:
    # metres written as millimetres: values 1000 times too small, all within the bounds
    lines = []
    for line in CSV.splitlines():
        cells = line.split(",")
        if line.startswith("S") and len(cells) == 6:
            cells[5] = f"{float(cells[5]) / 1000:.6f}"
        lines.append(",".join(cells))
    err = _refusal("\n".join(lines))
    assert err.field == "observations_csv.header" and "Name the column d_m" in err.rule


def test_the_right_units_pass_and_give_the_papers_variance_factor() -> None:
    vf = _variance_factor(CSV)
    assert 0.3 < vf < 3
    assert _variance_factor(CSV.replace(",", ";").replace(".", ",")) == pytest.approx(vf)


def test_faces_kept_apart_carry_their_face_and_line() -> None:
    obs = read_csv(CSV, "separate").observations
    first = obs[0]
    assert (first.station, first.target, first.face, first.line) == ("S1", "T1", 1, 5)
    assert {o.face for o in obs} == {1, 2}
    out = study.run({**_body(CSV), "faces": "separate"})
    blunder = out["rejected"][0]  # the largest w first: the 10 mm blunder
    assert (blunder["station"], blunder["target"], blunder["kind"]) == ("S2", "T7", "d")
    assert blunder["face"] == 1
    assert CSV.splitlines()[blunder["line"] - 1].startswith("S2,T7,1,")
    assert f"S2>T7 d face 1 (line {blunder['line']}" in out["message"]  # named up front


def test_json_distances_in_metres_are_refused_not_adjusted_into_a_shrunken_network() -> None:
    """Angles fix a network's shape but not its size: distances 1000 times too small
    otherwise adjust into a network 1000 times too small, passing the global test."""
    import math

    obs = read_observations(CSV)
    js = [
        {
            "station": o.station,
            "target": o.target,
            "kind": o.kind,
            "value": math.degrees(o.value) if o.kind != "d" else o.value / 1000,
        }
        for o in obs
    ]
    body = {**_body(CSV), "observations": js}
    body.pop("observations_csv")
    with pytest.raises(InvalidInput) as info:
        study.run(body)
    assert info.value.field == "observations" and "Are they in m?" in info.value.rule
    for o in js:
        if o["kind"] == "d":
            o["value"] *= 1000
    assert study.run(body)["global_test"]["passed"]


def test_a_two_face_readings_worst_case_is_one_faces_bound_for_angles_and_distances() -> None:
    """One rule (issue 40): a mean of two readings each within +-b is within +-b, so a
    combined reading's bound is one face's, for distances as for angles; its standard
    uncertainty is the mean's (divided by sqrt 2)."""
    import math

    from caldoe.optim.networks.adjustment import solve
    from caldoe.optim.networks.layout import bounds

    one = study.network_from({**_body(CSV), "faces": "separate"})
    two = study.network_from(_body(CSV))
    s1, s2 = solve(one), solve(two)
    b1, b2 = bounds(one, s1.rows, s1.std), bounds(two, s2.rows, s2.std)
    key = ("S1", "T1")
    for kind in ("hz", "v", "d"):
        i1 = next(
            i
            for i, o in enumerate(one.observations)
            if (o.station, o.target, o.kind) == (*key, kind)
        )
        i2 = next(
            i
            for i, o in enumerate(two.observations)
            if (o.station, o.target, o.kind) == (*key, kind)
        )
        assert two.observations[i2].repeats == 2
        assert s2.std[i2] == pytest.approx(s1.std[i1] / math.sqrt(2), rel=1e-6)
        assert b2[i2] == pytest.approx(b1[i1], rel=1e-6), kind


def _in_gon(csv: str) -> str:
    lines = []
    for line in csv.splitlines():
        cells = line.split(",")
        if line.startswith("station"):
            line = line.replace("hz_deg", "hz_gon").replace("v_deg", "v_gon")
        elif len(cells) == 6 and not line.startswith("#"):
            cells[3] = f"{float(cells[3]) * 400 / 360:.7f}"
            cells[4] = f"{float(cells[4]) * 400 / 360:.7f}"
            line = ",".join(cells)
        lines.append(line)
    return "\n".join(lines) + "\n"


def test_angles_given_in_gon_come_back_in_gon_and_their_errors_in_mgon() -> None:
    deg = study.run({**_body(CSV), "faces": "separate"})
    gon = study.run({**_body(_in_gon(CSV)), "faces": "separate"})
    assert gon["global_test"]["variance_factor"] == pytest.approx(
        deg["global_test"]["variance_factor"], rel=1e-4
    )
    for a, b in zip(deg["observations"], gon["observations"], strict=True):
        assert (a["station"], a["target"], a["kind"]) == (b["station"], b["target"], b["kind"])
        if a["kind"] == "d":
            assert b["unit"] == "mm" and b["error_unit"] == "mm"
            continue
        assert (b["unit"], b["error_unit"]) == ("gon", "mgon")
        assert b["value"] == pytest.approx(a["value"] * 400 / 360, abs=1e-6)
        assert b["std"] == pytest.approx(a["std"] / 3.24, rel=1e-9)
        assert b["mdb"] == pytest.approx(a["mdb"] / 3.24, rel=1e-3)
        assert b["residual"] == pytest.approx(a["residual"] / 3.24, abs=0.02)


def test_a_group_column_names_each_readings_variance_group() -> None:
    from caldoe.optim.networks.observations_csv import read_csv

    text = "station,target,face,group,v_deg,d_mm\nS1,T1,1,monday,90,1000.0\nS1,T2,1,,80,2000.0\n"
    obs = read_csv(text).observations
    assert [(o.target, o.group) for o in obs] == [
        ("T1", "monday"),
        ("T1", "monday"),
        ("T2", None),
        ("T2", None),
    ]


def test_a_target_height_column_and_its_two_faces() -> None:
    from caldoe.optim.errors import InvalidInput
    from caldoe.optim.networks.observations_csv import read_csv

    text = (
        "station,target,face,th_m,hz_deg,v_deg\n"
        "S1,T1,1,1.3,10,80\nS1,T1,2,1.3,190,280\nS1,T2,1,0,20,85\n"
    )
    obs = read_csv(text).observations
    assert [(o.target, o.target_height) for o in obs] == [
        ("T1", 1300.0),
        ("T1", 1300.0),
        ("T2", 0.0),
        ("T2", 0.0),
    ]
    with pytest.raises(InvalidInput) as exc:
        read_csv(text.replace("S1,T1,2,1.3", "S1,T1,2,1.4"))
    assert exc.value.field == "observations_csv.line3.th_m" and "different" in exc.value.rule
