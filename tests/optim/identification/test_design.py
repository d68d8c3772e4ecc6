"""Pose design (thesis 6.3 as optimal experimental design): relaxation, exchange, Ipopt."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.identification.design import design_poses, pool, value
from tests.optim.identification.conftest import thesis_model

RNG = np.random.default_rng(21)
CANDIDATES = RNG.uniform(-np.pi, np.pi, (1000, 6))


@pytest.mark.parametrize("criterion", ["D", "A", "E"])
def test_design_beats_random_designs_and_sits_within_the_gap(pair, criterion: str) -> None:
    model = thesis_model()
    d = design_poses(model, pair, CANDIDATES, 20, criterion, refine_joints=False)
    pl = pool(model, pair, CANDIDATES)
    rng = np.random.default_rng(5)
    random_best = max(
        float(
            value(pl.information[rng.choice(len(pl.joints), 20, replace=False)].sum(0), criterion)
        )
        for _ in range(100)
    )
    assert d.final >= random_best
    # The relaxation bounds every 20-pose design of the pool; the answer is within the gap.
    assert d.relaxation.bound >= d.final - 1e-6 * abs(d.final)
    assert d.relaxation.bound - d.final <= d.gap + 1e-9
    assert d.gap <= 0.05 * abs(d.relaxation.bound)
    assert d.steps["exchanged"] >= d.steps["rounded"]
    assert len(set(d.chosen.tolist())) == 20 and pair.visibility(d.points).all()


def test_knowing_the_instruments_gives_better_parameters(pair) -> None:
    """Designed with each pose's own triangulation covariance, the poses beat a design that
    weights every pose equally, both judged with the true per-pose covariances."""
    model = thesis_model()
    ours = design_poses(model, pair, CANDIDATES, 20, "A", refine_joints=False)
    blind = design_poses(model, pair, CANDIDATES, 20, "A", refine_joints=False, weighting="equal")
    true = pool(model, pair, CANDIDATES).information
    ours_a = -float(value(true[ours.chosen].sum(0), "A"))
    blind_a = -float(value(true[blind.chosen].sum(0), "A"))
    assert ours_a < blind_a
    # Equal weights pick points the theodolites see worse: farther or at flatter angles.
    cov = pair.covariances
    assert np.mean(np.trace(cov(ours.points), axis1=1, axis2=2)) < np.mean(
        np.trace(cov(blind.points), axis1=1, axis2=2)
    )


def test_ipopt_refinement_improves_and_keeps_the_sight_limits(pair) -> None:
    model = thesis_model()
    d = design_poses(model, pair, CANDIDATES[:300], 12, "D")
    assert d.refinement is not None and d.steps["refined"] > d.steps["exchanged"]
    assert d.final == pytest.approx(d.steps["refined"])
    assert pair.visibility(d.points).all()
    assert np.all(np.abs(d.joints) <= np.pi + 1e-9)
    # It also places the robot when allowed: a nearer robot is measured better.
    bounds = np.array([[600.0, 1000.0], [1800.0, 2500.0], [-300.0, -300.0]])
    placed = design_poses(model, pair, CANDIDATES[:300], 12, "D", placement_bounds=bounds)
    assert placed.final >= d.final - 1e-9
    assert np.all(placed.placement >= bounds[:, 0] - 1e-6)
    assert np.all(placed.placement <= bounds[:, 1] + 1e-6)


def test_bad_designs_are_refused_with_the_field(pair) -> None:
    model = thesis_model()
    with pytest.raises(InvalidInput) as e:
        design_poses(model, pair, CANDIDATES[:50], 2, "D")
    assert e.value.field == "poses"
    with pytest.raises(InvalidInput) as e:
        design_poses(model, pair, CANDIDATES[:50], 10, "G")
    assert e.value.field == "criterion"
    with pytest.raises(InvalidInput) as e:
        design_poses(model, pair, CANDIDATES[:50], 10, "E", refine_joints=True, weighting="odd")
    assert e.value.field == "weighting"


def test_a_design_no_pose_can_make_is_refused_naming_the_parameters() -> None:
    """The fuzz's request: planar_2r with its tool point on the last joint (Y_t = 0).  No
    pose sees the combination of d2, Z_t, Z_c1 and d1, so every criterion is infinite; it
    crashed the worker (Clarabel panicked on the degenerate cone) and later answered -inf."""
    from caldoe.optim.catalogue import ANALYSIS_STUDIES

    with pytest.raises(InvalidInput) as info:
        ANALYSIS_STUDIES["pose_design"].run(
            {"study": "pose_design", "robot": "planar_2r", "criterion": "A", "tool": {"Y_t": 0.0}}
        )
    assert info.value.field == "parameters" and "invisible" in info.value.rule


def test_a_panicking_conic_solver_is_a_solver_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    """Clarabel's Rust panics reach Python as pyo3's PanicException, a BaseException that
    would end a worker process: relax_conic turns it into a SolverError, after the next
    solver failed too (the design then answers status no_bound)."""
    import cvxpy as cp

    from caldoe.optim.errors import SolverError
    from caldoe.optim.identification.relaxation import relax_conic

    PanicException = type("PanicException", (BaseException,), {})  # as pyo3 defines it

    def panic(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        raise PanicException("Eigval error: Eigen(1)")

    monkeypatch.setattr(cp.Problem, "solve", panic)
    info = np.stack([np.eye(3)] * 6)
    with pytest.raises(SolverError, match="Eigval"):
        relax_conic(info, 3, "A")


@pytest.mark.parametrize("weighting", ["triangulation", "equal"])
def test_the_pool_built_in_blocks_is_the_pool(
    pair, weighting: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The candidates go through in blocks, the deadline checked between: the same pool,
    the dropped count and the equal weighting's pool-wide mean variance included; and a
    pool begun past the deadline stops naming ``candidates``."""
    from caldoe.optim import budget
    from caldoe.optim.errors import TimeLimitReached
    from caldoe.optim.identification import design

    model = thesis_model()
    whole = pool(model, pair, CANDIDATES, weighting)
    monkeypatch.setattr(design, "POOL_BLOCK", 7)
    blocks = pool(model, pair, CANDIDATES, weighting)
    assert whole.dropped > 0 and whole.dropped == blocks.dropped
    np.testing.assert_array_equal(blocks.joints, whole.joints)
    np.testing.assert_allclose(blocks.information, whole.information, rtol=1e-12, atol=0)
    assert blocks.mean_variance == pytest.approx(whole.mean_variance, rel=1e-12)
    with budget.time_limit(0.0), pytest.raises(TimeLimitReached) as stop:
        pool(model, pair, CANDIDATES, weighting)
    assert stop.value.field == "candidates"
