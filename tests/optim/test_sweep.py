"""Sweeps: every point equals a separate analysis; optimize_rest no worse than a design."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.analysis import analyze
from caldoe.optim.design import DesignSettings, optimize
from caldoe.optim.errors import InvalidInput
from caldoe.optim.studies import JOINT_ORIENTATION, LINK_COMPLIANCE, POINT, PRECALIBRATION
from caldoe.optim.sweep import MAX_POINTS, sweep


def _assert_points_equal_analyses(result, study, **kw) -> int:  # type: ignore[no-untyped-def]
    checked = 0
    for p in result.points:
        if p.estimates is None:
            continue
        a = analyze(study, setup=p.values, **kw)
        for e in a.estimates:
            got = p.estimates[e.name]
            for mine, theirs in (
                (got.value, e.value),
                (got.worst_case, e.worst_case),
                (got.standard_uncertainty, e.standard_uncertainty),
                (got.thesis_intermediate, e.thesis_intermediate),
            ):
                if theirs is None:  # the thesis measure: closed form only
                    assert mine is None
                    continue
                assert mine == pytest.approx(theirs, rel=1e-12, abs=1e-300)
        checked += 1
    return checked


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_a_sweep_equals_separate_analyses(estimator: str) -> None:
    r = sweep(PRECALIBRATION, [("L", np.linspace(600, 3000, 25))], estimator=estimator)
    assert [p.status for p in r.points] == ["ok"] * 25 and r.complete
    assert _assert_points_equal_analyses(r, PRECALIBRATION, estimator=estimator) == 25


@pytest.mark.parametrize("estimator", ["closed_form", "least_squares"])
def test_a_grid_of_a_chained_study_equals_separate_analyses(estimator: str) -> None:
    pre = analyze(PRECALIBRATION, estimator=estimator)
    axes = [("R_p", [200, 500, 900]), ("Y_c", [1800, 2500, 3200])]
    r = sweep(JOINT_ORIENTATION, axes, inputs=pre.source, estimator=estimator)
    assert [tuple(p.values.values()) for p in r.points][:4] == [
        (200, 1800),
        (200, 2500),
        (200, 3200),
        (500, 1800),
    ]  # row-major, the last axis fastest
    n = _assert_points_equal_analyses(r, JOINT_ORIENTATION, inputs=pre.source, estimator=estimator)
    assert n == 9


def test_points_outside_the_domain_or_the_lab_are_marked() -> None:
    pre = analyze(PRECALIBRATION)
    r = sweep(POINT, [("Y", [-500, 100, 1500])], inputs=pre.source)
    statuses = [p.status for p in r.points]
    assert statuses[0] == "domain" and r.points[0].estimates is None
    assert "in_front" in r.points[0].rules
    assert statuses[1] == "lab" and r.points[1].estimates is not None  # too close to focus
    assert any("focus" in rule for rule in r.points[1].rules)
    assert statuses[2] == "ok"


def test_the_used_structure_options_apply() -> None:
    r = sweep(LINK_COMPLIANCE, [("x_2", [300, 600])], options={"gauges": 2, "loads": 1})
    assert set(r.points[0].setup) == {"L", "x_1", "x_2", "P_1", "EI", "K"}
    _assert_points_equal_analyses(r, LINK_COMPLIANCE, options={"gauges": 2, "loads": 1})


def test_optimize_rest_is_no_worse_than_separate_designs() -> None:
    values = [1000.0, 1600.0, 2400.0]
    settings = DesignSettings(starts=4)
    r = sweep(PRECALIBRATION, [("L", values)], optimize_rest=True, settings=settings)
    assert r.optimize_rest and all(p.status == "ok" for p in r.points)
    others = [n for n in PRECALIBRATION.setup_names if n != "L"]
    for p, value in zip(r.points, values, strict=True):
        assert p.setup["L"] == pytest.approx(value)
        alone = optimize(PRECALIBRATION, setup={"L": value}, free=others, settings=settings)
        assert p.objective_value <= alone.objective_value * (1 + 1e-6)
    # re-optimizing the rest beats the fixed default set-up at every L
    fixed = sweep(PRECALIBRATION, [("L", values)])
    for p, q in zip(r.points, fixed.points, strict=True):
        assert p.estimates["L"].worst_case <= q.estimates["L"].worst_case


def test_bad_axes_are_refused_by_field() -> None:
    with pytest.raises(InvalidInput) as err:
        sweep(PRECALIBRATION, [("Q", [1.0])])
    assert err.value.field == "sweep.axes.0.name"
    with pytest.raises(InvalidInput) as err:
        sweep(PRECALIBRATION, [("L", [1.0]), ("L", [2.0])])
    assert err.value.field == "sweep.axes.1.name"
    with pytest.raises(InvalidInput) as err:
        sweep(PRECALIBRATION, [("Y1", [1.0], ["Q"])])
    assert err.value.field == "sweep.axes.0.tied"
    with pytest.raises(InvalidInput) as err:
        sweep(PRECALIBRATION, [("L", range(200)), ("R", range(MAX_POINTS // 100))])
    assert err.value.field == "sweep.axes"
    with pytest.raises(InvalidInput) as err:
        sweep(PRECALIBRATION, [("L", [1000.0])], optimize_rest=True, free=["L"])
    assert err.value.field == "free"


def test_tied_variables_move_together() -> None:
    """Fig. 5.2 varies "the Y distance": both theodolites' Y1 and Y2 at once."""
    r = sweep(PRECALIBRATION, [("Y1", [1400, 2500, 4000], ["Y2"])])
    assert [(p.values["Y1"], p.values["Y2"]) for p in r.points] == [
        (1400, 1400),
        (2500, 2500),
        (4000, 4000),
    ]
    _assert_points_equal_analyses(r, PRECALIBRATION)
    errors = [p.estimates["L"].worst_case for p in r.points]
    assert errors == sorted(errors)  # the thesis: all errors fall as Y shrinks
