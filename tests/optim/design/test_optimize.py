"""The design optimizer on the pre-calibration and point studies."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from caldoe.optim.analysis import analyze, resolve_lab, structure
from caldoe.optim.chain import given
from caldoe.optim.design import DesignSettings, Objective, Status, ipopt, optimize
from caldoe.optim.design.ipopt import get_solver
from caldoe.optim.design.optimize import design_problem
from caldoe.optim.design.problem import Structure, build_nlp, feasible_minimum
from caldoe.optim.errors import InvalidInput
from caldoe.optim.instruments import Instrument
from caldoe.optim.studies import JOINT_STIFFNESS, POINT, PRECALIBRATION
from caldoe.optim.units import to_internal

INITIAL = {"L": 1610, "R": 1850, "r1": 900, "X1": 100, "Y1": 1500, "Y2": 1500}


@pytest.fixture(scope="module")
def best():  # type: ignore[no-untyped-def]
    return optimize(PRECALIBRATION, setup=INITIAL)


def _grid_best(points_per_axis: int) -> float:
    """Best feasible objective of a dense grid over the default box (the thesis's search)."""
    inst = Instrument()
    nlp, p, _, _ = design_problem(
        PRECALIBRATION,
        analyze(PRECALIBRATION, setup=INITIAL),
        instrument=inst,
        inputs=None,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(PRECALIBRATION, None),
        weights=np.ones(3),
    )
    axes = [np.linspace(*v.bounds, points_per_axis) for v in PRECALIBRATION.setup]
    grid = np.array(list(itertools.product(*axes)))
    return feasible_minimum(nlp, grid, p)[0]


def test_optimal_inside_the_bounds_and_no_worse_than_a_dense_grid(best) -> None:  # type: ignore[no-untyped-def]
    assert best.status == "optimal"
    for name, (lo, hi) in best.bounds.items():
        assert lo - 1e-6 <= best.setup[name] <= hi + 1e-6
    assert best.objective_value <= _grid_best(8) * (1 + 1e-9)
    assert best.objective_value < 0.2 * best.initial_objective_value
    # the multistart stops once three converged starts agree on the best objective
    assert best.successful_starts == len(best.starts) == 3 and best.starts_planned == 8
    assert "agree" in best.stop_reason
    values = [s.objective_value for s in best.starts]
    assert max(values) - min(values) <= 1e-6 * best.objective_value


def test_every_start_runs_without_agreement_and_the_early_stop_loses_nothing(best) -> None:  # type: ignore[no-untyped-def]
    every = optimize(PRECALIBRATION, setup=INITIAL, settings=DesignSettings(agree=0))
    assert len(every.starts) == 8 and every.stop_reason == "every start ran"
    assert best.objective_value <= every.objective_value * (1 + 1e-6)


def test_the_multistart_goes_on_while_its_starts_scatter_over_local_optima() -> None:
    # joint stiffness: its starts reach four local optima, and three of the first six agree
    # on the best so far (59.33) before the seventh finds 57.88; the share rule (70 % of the
    # converged starts must agree) keeps the multistart going, a bare count would not
    pre = analyze(PRECALIBRATION).source
    every = optimize(JOINT_STIFFNESS, inputs=pre, settings=DesignSettings(agree=0))
    default = optimize(JOINT_STIFFNESS, inputs=pre)
    count_only = optimize(JOINT_STIFFNESS, inputs=pre, settings=DesignSettings(agree_share=1e-3))
    values = sorted({round(s.objective_value, 4) for s in every.starts if s.objective_value})
    assert len(values) >= 3  # the premise: the starts scatter
    assert default.objective_value == pytest.approx(every.objective_value, rel=1e-9)
    assert count_only.objective_value > every.objective_value * (1 + 1e-3)
    assert "agree" in count_only.stop_reason and len(count_only.starts) < 8


def test_the_request_that_measures_the_hessians_gets_the_answer_of_the_later_ones(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # joint stiffness: from its second start the limited-memory Hessian lands in a better
    # local optimum than the exact one that serves the structure; the first request, which
    # measures both, must still answer as the later ones do
    monkeypatch.setattr(ipopt, "_HESSIAN_CHOICE", type(ipopt._HESSIAN_CHOICE)())
    source = analyze(PRECALIBRATION).source
    settings = DesignSettings(starts=2, agree=0)
    first = optimize(JOINT_STIFFNESS, inputs=source, settings=settings)
    again = optimize(JOINT_STIFFNESS, inputs=source, settings=settings)
    assert first.hessian == again.hessian
    assert [s.objective_value for s in first.starts] == [s.objective_value for s in again.starts]
    assert first.setup == again.setup


def test_progress_is_reported_after_every_start() -> None:
    seen: list[tuple[int, int, float | None]] = []
    optimize(
        PRECALIBRATION,
        setup=INITIAL,
        settings=DesignSettings(
            starts=4, agree=0, on_start=lambda k, n, b, t: seen.append((k, n, b))
        ),
    )
    # once when the solver is built (none done), then after each start
    assert [k for k, _, _ in seen] == [0, 1, 2, 3, 4] and {n for _, n, _ in seen} == {4}
    assert seen[0][2] is None
    bests = [b for _, _, b in seen[1:]]
    assert all(b is not None for b in bests) and bests == sorted(bests, reverse=True)


@pytest.mark.parametrize("hessian", ["exact", "limited-memory"])
def test_both_hessians_reach_the_same_optimum(best, hessian: str) -> None:  # type: ignore[no-untyped-def]
    r = optimize(PRECALIBRATION, setup=INITIAL, settings=DesignSettings(hessian=hessian))
    assert r.hessian == hessian
    assert r.objective_value == pytest.approx(best.objective_value, rel=1e-6)


def test_lab_constraints_hold_and_the_thesis_trends_show(best) -> None:  # type: ignore[no-untyped-def]
    s = best.setup
    assert s["Y1"] >= 1400 - 1e-6 and s["Y2"] >= 1400 - 1e-6
    assert s["R"] - s["r1"] >= 50 - 1e-6
    # all errors fall as Y shrinks and the gamma errors as R grows: both at their limits
    names = {c.name for c in best.active_constraints}
    assert {"focus_Y1", "focus_Y2", "R_upper_bound"} <= names


def test_local_optimality_by_feasible_perturbations(best) -> None:  # type: ignore[no-untyped-def]
    """No small feasible move of the set-up improves the objective (first-order check)."""
    rng = np.random.default_rng(0)
    base = best.objective_value
    for _ in range(30):
        trial = {k: v + rng.normal(0, 2.0) for k, v in best.setup.items()}
        trial["Y1"] = max(trial["Y1"], 1400.0)
        trial["Y2"] = max(trial["Y2"], 1400.0)
        trial["R"] = min(trial["R"], 3000.0)
        r = optimize(PRECALIBRATION, setup=trial, settings=DesignSettings(starts=1, max_iter=1))
        assert r.initial_objective_value >= base * (1 - 1e-9)


def test_multiplier_predicts_the_price_of_the_focusing_distance(best) -> None:  # type: ignore[no-untyped-def]
    mult = sum(
        c.multiplier for c in best.active_constraints if c.field == "lab.min_focus_distance_mm"
    )
    step = 10.0
    worse = optimize(PRECALIBRATION, setup=INITIAL, lab={"min_focus_distance_mm": 1400 + step})
    fd = (worse.objective_value - best.objective_value) / step
    assert mult > 0
    assert mult == pytest.approx(fd, rel=0.05)


def test_upper_bound_multiplier_predicts_a_longer_ruler(best) -> None:  # type: ignore[no-untyped-def]
    (c,) = [c for c in best.active_constraints if c.name == "R_upper_bound"]
    longer = optimize(PRECALIBRATION, setup=INITIAL, bounds={"R": [500, 3010]})
    fd = (longer.objective_value - best.objective_value) / 10.0
    assert c.multiplier < 0
    assert c.multiplier == pytest.approx(fd, rel=0.05)


def test_infeasible_lab_is_an_answer_naming_the_constraints() -> None:
    r = optimize(PRECALIBRATION, setup=INITIAL, lab={"min_focus_distance_mm": 4500})
    assert r.status == Status.INFEASIBLE.value
    assert {v.name for v in r.violated_constraints} == {"focus_Y1", "focus_Y2"}
    assert r.analysis is None and r.objective_value is None
    assert r.initial.estimate("L").worst_case > 0


@pytest.mark.parametrize("measure", ["worst_case", "standard"])
@pytest.mark.parametrize("form", ["sum_of_squares", "max"])
def test_every_objective_converges_and_improves(measure: str, form: str) -> None:
    r = optimize(PRECALIBRATION, setup=INITIAL, objective=Objective(measure, form))
    assert r.status == "optimal"
    a = r.analysis
    assert a is not None
    key = "worst_case" if measure == "worst_case" else "standard_uncertainty"
    errs = np.array([getattr(e, key) for e in a.estimates]) * np.array([1, 3600, 3600])
    expected = np.sum(errs**2) if form == "sum_of_squares" else np.max(errs)
    assert r.objective_value == pytest.approx(expected, rel=1e-9)
    assert r.objective_value < r.initial_objective_value


def test_least_squares_design_matches_closed_form_design() -> None:
    a = optimize(PRECALIBRATION, setup=INITIAL, estimator="closed_form")
    b = optimize(PRECALIBRATION, setup=INITIAL, estimator="least_squares")
    assert b.objective_value == pytest.approx(a.objective_value, rel=1e-6)


def test_fixed_variables_stay_and_weights_steer() -> None:
    r = optimize(PRECALIBRATION, setup=INITIAL, free=["R", "r1"])
    assert r.status == "optimal"
    for k in ("L", "X1", "Y1", "Y2"):
        assert r.setup[k] == pytest.approx(INITIAL[k], abs=1e-9)
    only_l = optimize(
        PRECALIBRATION,
        setup=INITIAL,
        objective=Objective(weights={"L": 1, "gamma1": 0, "gamma2": 0}),
    )
    assert only_l.analysis.estimate("L").worst_case <= r.analysis.estimate("L").worst_case


def test_one_solver_per_structure_is_reused() -> None:
    inst = Instrument()
    st = Structure(
        structure(PRECALIBRATION, inst), "closed_form", "worst_case", "sum_of_squares", 0
    )
    settings = DesignSettings()
    assert get_solver(build_nlp(st), settings) is get_solver(build_nlp(st), settings)
    a = optimize(PRECALIBRATION, setup=INITIAL, instrument=Instrument(azimuth_arcsec=1))
    b = optimize(PRECALIBRATION, setup=INITIAL, instrument=Instrument(azimuth_arcsec=10))
    assert a.status == b.status == "optimal"
    assert a.objective_value < b.objective_value


def test_seeded_multistart_is_reproducible() -> None:
    a = optimize(PRECALIBRATION, setup=INITIAL, settings=DesignSettings(starts=5, seed=7))
    b = optimize(PRECALIBRATION, setup=INITIAL, settings=DesignSettings(starts=5, seed=7))
    assert [s.start for s in a.starts] == [s.start for s in b.starts]
    assert a.starts[0].start == pytest.approx(INITIAL)


def test_iteration_limit_is_reported_not_raised() -> None:
    r = optimize(PRECALIBRATION, setup=INITIAL, settings=DesignSettings(starts=2, max_iter=2))
    assert r.status == "not_converged"
    assert all(s.status == "not_converged" for s in r.starts)


def test_point_design_with_carried_in_baseline() -> None:
    base = given(
        ["L", "gamma1", "gamma2"],
        ["mm", "deg", "deg"],
        [1610, 0, 0],
        [[0.01, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]],
    )
    r = optimize(POINT, setup={"X": 800, "Y": 1500, "Z": 300}, inputs=base)
    assert r.status == "optimal"
    x, y, z = (r.setup[k] for k in "XYZ")
    assert np.sqrt(x**2 + y**2 + z**2) >= 1400 - 1e-6
    assert r.objective_value < r.initial_objective_value


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"bounds": {"L": [3000, 500]}}, "bounds.L"),
        ({"bounds": {"Q": [0, 1]}}, "bounds.Q"),
        ({"bounds": {"L": [0, float("inf")]}}, "bounds.L"),
        ({"free": ["nope"]}, "free"),
        ({"objective": Objective(weights={"L": -1})}, "objective.weights.L"),
        ({"objective": Objective(measure="median")}, "objective.measure"),
        ({"setup": {"r1": 5000}}, "setup.r1"),
    ],
)
def test_bad_design_requests_are_refused(kwargs: dict, field: str) -> None:  # type: ignore[type-arg]
    kwargs = {"setup": INITIAL, **kwargs}
    with pytest.raises(InvalidInput) as info:
        optimize(PRECALIBRATION, **kwargs)
    assert info.value.field == field


def test_internal_units_round_trip() -> None:
    assert to_internal("deg") * 180 == pytest.approx(np.pi)


def test_the_nlp_carries_only_the_weighted_estimates() -> None:
    """Zero-weight estimates are computed for the answer, not carried in the NLP, and the
    optimum is the one of the full problem (checked against a dense grid of the same)."""
    only_l = Objective(weights={"L": 1.0, "gamma1": 0.0, "gamma2": 0.0})
    r = optimize(PRECALIBRATION, setup=INITIAL, objective=only_l)
    assert r.status == "optimal"
    nlp, p, _, _ = design_problem(
        PRECALIBRATION,
        analyze(PRECALIBRATION, setup=INITIAL),
        instrument=Instrument(),
        inputs=None,
        estimator="closed_form",
        measure="worst_case",
        form="sum_of_squares",
        lab=resolve_lab(PRECALIBRATION, None),
        weights=np.array([1.0, 0.0, 0.0]),
    )
    assert nlp.active == (0,) and {q for q, _ in nlp.pairs} == {0}
    n_primitives = nlp.structure.built.n_obs  # 6 azimuths, 2 ruler lengths
    assert nlp.n_t == 2 * len(nlp.pairs) <= 2 * n_primitives
    full = build_nlp(dataclasses.replace(nlp.structure, active=()))
    assert full.n_t > 2 * n_primitives  # every estimate: more epigraph terms
    assert r.analysis is not None
    assert {e.name for e in r.analysis.estimates} == {"L", "gamma1", "gamma2"}
    axes = [np.linspace(*v.bounds, 6) for v in PRECALIBRATION.setup]
    grid = np.array(list(itertools.product(*axes)))
    assert r.objective_value <= feasible_minimum(nlp, grid, p)[0] * (1 + 1e-9)
