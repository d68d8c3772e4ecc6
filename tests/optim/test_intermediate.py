"""The thesis's Appendix B measure: intermediates' worst cases summed as independent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.analysis import analyze, resolve_setup, setup_vector, structure
from caldoe.optim.analysis.intermediate import sight_groups
from caldoe.optim.chain import given
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import JOINT_ANGLE, POINT, PRECALIBRATION, STUDIES

DEG = math.pi / 180
ARCSEC = DEG / 3600


def test_the_precalibration_has_no_intermediates_and_equals_the_exact_worst_case() -> None:
    a = analyze(PRECALIBRATION, setup={"L": 2000, "R": 2400, "r1": 1000, "Y1": 1800})
    for e in a.estimates:
        assert e.thesis_intermediate == pytest.approx(e.worst_case, rel=1e-12)


def _baseline() -> tuple:  # type: ignore[type-arg]
    wc = np.array([0.4, 0.02 * DEG, 0.03 * DEG])  # L mm, gamma1, gamma2 rad
    src = given(
        ["L", "gamma1", "gamma2"],
        ["mm", "deg", "deg"],
        [1610.0, 0.2, -0.3],
        np.diag([0.04, 1e-4, 2e-4]).tolist(),
        [0.4, 0.02, 0.03],
        field="baseline",
    )
    return src, wc


def test_a_point_by_hand_b_3_3() -> None:
    """B.3.3 as printed: X at one level (each reading's and each baseline quantity's bound
    times its partial, by central differences of the triangulation A.2.1), then Y through
    X, then Z through X and Y, with the partials of A.2.2 and A.2.3 written out by hand."""
    src, wc_b = _baseline()
    inst = Instrument(azimuth_arcsec=3, elevation_arcsec=3)
    a = analyze(POINT, setup={"X": 700, "Y": 1900, "Z": 250}, inputs=src, instrument=inst)
    built = structure(POINT, inst)
    b0 = src.values
    m0 = np.asarray(built.readings(np.array([700.0, 1900.0, 250.0]), b0).full()).ravel()

    def x_of(m: np.ndarray, b: np.ndarray) -> float:
        return float(np.asarray(built.closed_form(m, b).full()).ravel()[0])

    d_read = 3 * ARCSEC
    dx = 0.0
    for j in range(3):
        h = np.zeros(3)
        h[j] = 1e-7
        dx += abs((x_of(m0 + h, b0) - x_of(m0 - h, b0)) / 2e-7) * d_read
    for j in range(3):
        h = np.zeros(3)
        h[j] = 1e-6 * max(abs(b0[j]), 1.0)
        dx += abs((x_of(m0, b0 + h) - x_of(m0, b0 - h)) / (2 * h[j])) * wc_b[j]
    X, Y, Z = 700.0, 1900.0, 250.0
    alpha_p, phi = m0[0] - b0[1], m0[2]  # A's azimuth from AB, the elevation
    r = math.hypot(X, Y)
    assert math.tan(alpha_p) == pytest.approx(Y / X) and math.tan(phi) == pytest.approx(Z / r)
    dy = abs(Y / X) * dx + abs(X / math.cos(alpha_p) ** 2) * (d_read + wc_b[1])
    dz = (
        abs(X * math.tan(phi) / r) * dx
        + abs(Y * math.tan(phi) / r) * dy
        + abs(r / math.cos(phi) ** 2) * d_read
    )
    got = np.array([e.thesis_intermediate for e in a.estimates])
    np.testing.assert_allclose(got, [dx, dy, dz], rtol=1e-6)
    exact = np.array([e.worst_case for e in a.estimates])
    assert np.all(got >= exact * (1 - 1e-12))


def test_the_b_3_3_worked_example_gives_10_61_mm() -> None:
    """Issue 28: the point (805, 3000, 0) with the thesis lab's pre-calibration.  B.3.3
    gives dY = (Y/X) dX + X sec^2(alpha) d(alpha) = 10.61 mm (the one-level sum had given
    5.707 mm)."""
    src = analyze(PRECALIBRATION).source  # the thesis lab, its readings carried on
    a = analyze(POINT, setup={"X": 805, "Y": 3000, "Z": 0}, inputs=src)
    got = {e.name: e.thesis_intermediate for e in a.estimates}
    assert got["Y"] == pytest.approx(10.61, abs=0.005)
    assert got["X"] == pytest.approx(1.531, abs=0.0005)


def test_a_joint_angle_by_hand_b_7_3() -> None:
    """B.7.3: the angle's partials with respect to the two tool points' coordinates (central
    differences through their sight readings) times each point's own B.3 bound, which the
    point study gives at those points."""
    src, _ = _baseline()
    inst = Instrument()
    setup = {"X_t": 900, "Y_t": 1700, "Z_t": 100, "R_d": 600}
    a = analyze(JOINT_ANGLE, setup=setup, inputs=src, instrument=inst)
    built = structure(JOINT_ANGLE, inst, {"axis": "z"})
    point = structure(POINT, inst)
    b0 = src.values
    s = setup_vector(JOINT_ANGLE, resolve_setup(JOINT_ANGLE, setup))
    m0 = np.asarray(built.readings(s, b0).full()).ravel()
    pts = [np.asarray(point.closed_form(m0[3 * k : 3 * k + 3], b0).full()).ravel() for k in (0, 1)]

    def angle(p1: np.ndarray, p2: np.ndarray) -> float:
        m = np.concatenate([np.asarray(point.readings(p, b0).full()).ravel() for p in (p1, p2)])
        return float(np.asarray(built.closed_form(m, b0).full()).ravel()[0])

    expected = 0.0
    for k, p in enumerate(pts):
        own = analyze(POINT, setup=dict(zip("XYZ", p, strict=True)), inputs=src, instrument=inst)
        for c in range(3):
            h = np.zeros(3)
            h[c] = 1e-4
            plus = [q + (h if i == k else 0) for i, q in enumerate(pts)]
            minus = [q - (h if i == k else 0) for i, q in enumerate(pts)]
            slope = (angle(*plus) - angle(*minus)) / 2e-4
            expected += abs(slope) * own.estimates[c].thesis_intermediate
    theta = a.estimate("theta")
    assert theta.thesis_intermediate == pytest.approx(expected / DEG, rel=1e-5)
    assert theta.thesis_intermediate > 2 * theta.worst_case  # the baseline counted twice


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_the_thesis_measure_bounds_the_exact_worst_case(name: str) -> None:
    study = STUDIES[name]
    pre = analyze(PRECALIBRATION)
    a = analyze(study, inputs=pre.source if study.inputs else None)
    for e in a.estimates:
        assert e.thesis_intermediate >= e.worst_case * (1 - 1e-9), e.name
    ls = analyze(study, inputs=pre.source if study.inputs else None, estimator="least_squares")
    assert all(e.thesis_intermediate is None for e in ls.estimates)


def test_the_sight_groups_are_the_triangulated_points() -> None:
    built = structure(JOINT_ANGLE, Instrument(), {"axis": "z"})
    assert [
        tuple(built.observations[i].name for i in g) for g in sight_groups(built.observations)
    ] == [
        ("alpha_A1", "beta_A1", "phi_A1"),
        ("alpha_A2", "beta_A2", "phi_A2"),
    ]
    assert sight_groups(structure(PRECALIBRATION, Instrument()).observations) == []


def test_a_design_for_the_thesis_measure_minimises_it() -> None:
    """objective.measure thesis_intermediate: the objective is the weighted sum of the
    analysis's thesis_intermediate squared (objective units: mm, arc-seconds), and no design
    for the exact measure does better in it."""
    from caldoe.optim.design import Objective, optimize

    pre = analyze(PRECALIBRATION)
    thesis = optimize(POINT, inputs=pre.source, objective=Objective(measure="thesis_intermediate"))
    exact = optimize(POINT, inputs=pre.source)
    assert thesis.status == "optimal" and thesis.measure == "thesis_intermediate"
    total = sum(e.thesis_intermediate**2 for e in thesis.analysis.estimates)  # mm^2
    assert thesis.objective_value == pytest.approx(total, rel=1e-9)
    assert thesis.objective_value <= sum(e.thesis_intermediate**2 for e in exact.analysis.estimates)
    # the pre-calibration has no intermediates: the same design either way
    a = optimize(PRECALIBRATION, objective=Objective(measure="thesis_intermediate"))
    b = optimize(PRECALIBRATION)
    assert a.objective_value == pytest.approx(b.objective_value, rel=1e-6)


def test_the_thesis_measure_needs_the_closed_form() -> None:
    from caldoe.optim.design import Objective, optimize
    from caldoe.optim.errors import InvalidInput

    with pytest.raises(InvalidInput) as err:
        optimize(
            PRECALIBRATION,
            estimator="least_squares",
            objective=Objective(measure="thesis_intermediate"),
        )
    assert err.value.field == "objective.measure"


def test_appendix_bs_measure_is_null_with_a_warning_where_b33_is_singular() -> None:
    """At X_c1 = 0, B.3.3 divides by the sighted point's X: the measure was 1.42e16 mm
    with status ok and no warning (issue 40).  Now null, warned, and the exact worst case
    stays finite; a set-up away from it keeps its number."""
    import json
    from pathlib import Path

    from caldoe.optim.analysis.intermediate import SINGULAR_RATIO
    from caldoe.service import actions

    body = json.loads(
        (Path(__file__).resolve().parents[2] / "examples" / "link_parameters.json").read_text()
    )
    body["setup"]["X_c1"] = 0
    singular = actions.run(body, "analyze")
    a1 = singular.estimates["a1"]
    assert a1.thesis_intermediate is None and 0 < a1.worst_case < 10
    assert any(w.startswith("a1: Appendix B's measure") for w in singular.warnings)
    body["setup"]["X_c1"] = 800
    regular = actions.run(body, "analyze")
    for e in regular.estimates.values():
        assert e.thesis_intermediate is not None
        assert e.thesis_intermediate < SINGULAR_RATIO * e.worst_case
    assert not any("Appendix B" in w for w in regular.warnings)
