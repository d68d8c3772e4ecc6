"""The pose-design relaxation: a first-order method whose bound is certified, and the conic
solvers behind it."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.errors import SolverError
from caldoe.optim.identification import relaxation
from caldoe.optim.identification.design import pool
from caldoe.optim.identification.relaxation import (
    _Criterion,
    capped_scale,
    certified_bound,
    relax,
    relax_conic,
    relax_first_order,
)
from tests.optim.identification.conftest import thesis_model

RNG = np.random.default_rng(3)
CANDIDATES = RNG.uniform(-np.pi, np.pi, (250, 6))
N = 12


@pytest.fixture(scope="module")
def small_pool(pair):
    return pool(thesis_model(), pair, CANDIDATES)


@pytest.mark.parametrize("n", [1, 5, 20])
def test_the_water_level_keeps_the_weights_on_the_capped_simplex(n: int) -> None:
    v = np.random.default_rng(n).exponential(size=40) ** 3
    w = capped_scale(v, n)
    assert w.sum() == pytest.approx(n, rel=1e-12)
    assert np.all((w >= 0) & (w <= 1))
    free = w < 1
    # Below the cap the weights keep their proportions; every capped entry is larger.
    ratio = w[free] / v[free]
    assert np.allclose(ratio, ratio[0], rtol=1e-12)
    if (~free).any():
        assert v[~free].min() >= v[free].max()


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_gradient_and_hessian_match_finite_differences(small_pool, criterion: str) -> None:
    factors = small_pool.factors[:40]
    d = 1.0 / np.sqrt(np.einsum("kii->i", small_pool.information[:40]) / 40)
    crit = _Criterion(factors * d[None, :, None], criterion, d**2)
    w = np.random.default_rng(1).uniform(0.2, 0.8, 40)
    f, g, h = crit(w, np.arange(40), hessian=True)
    eye = np.eye(40)
    step = 1e-6
    fd_g = np.array([(crit(w + step * e)[0] - crit(w - step * e)[0]) / (2 * step) for e in eye])
    fd_h = np.array([(crit(w + step * e)[1] - crit(w - step * e)[1]) / (2 * step) for e in eye])
    assert np.allclose(g, fd_g, rtol=1e-6, atol=1e-9 * np.abs(g).max())
    assert np.allclose(h, fd_h, rtol=1e-5, atol=1e-6 * np.abs(h).max())


@pytest.fixture(scope="module")
def clarabel_optimum(small_pool):
    return {c: relax_conic(small_pool.information, N, c, ("CLARABEL",)) for c in ("D", "A")}


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_first_order_meets_the_conic_optimum_and_bounds_it(
    small_pool, clarabel_optimum, criterion: str
) -> None:
    ours = relax(small_pool.factors, N, criterion)
    exact = clarabel_optimum[criterion].bound
    assert ours.status == "optimal" and ours.solver == relaxation.FIRST_ORDER
    assert np.all((ours.weights >= 0) & (ours.weights <= 1))
    assert ours.weights.sum() == pytest.approx(N)
    # A valid bound: never below the true relaxed optimum; tight to the requested 1e-4.
    assert ours.bound >= exact - 1e-7 * abs(exact)
    assert ours.bound - exact <= 1e-4 * max(1.0, abs(exact))
    assert ours.value <= exact + 1e-7 * abs(exact)


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_the_certificate_bounds_the_optimum_from_any_feasible_weights(
    small_pool, clarabel_optimum, criterion: str
) -> None:
    """Uniform and random weights are far from optimal, yet their certificate still bounds the
    relaxed optimum from above (and their own value from below it)."""
    factors = small_pool.factors
    d = 1.0 / np.sqrt(np.einsum("kii->i", small_pool.information) / len(factors))
    crit = _Criterion(factors * d[None, :, None], criterion, d**2)
    shift = -2 * np.log(d).sum() if criterion == "D" else 0.0
    exact = clarabel_optimum[criterion].bound
    rng = np.random.default_rng(7)
    for w in (
        np.full(len(factors), N / len(factors)),
        capped_scale(rng.exponential(size=len(factors)), N),
    ):
        f, g = crit(w)
        assert f + shift <= exact + 1e-9 * abs(exact)
        assert certified_bound(f, g, w, N, criterion) + shift >= exact - 1e-9 * abs(exact)


def test_a_relaxation_stopped_at_its_deadline_still_bounds(small_pool, clarabel_optimum) -> None:
    d = 1.0 / np.sqrt(np.einsum("kii->i", small_pool.information) / len(small_pool.factors))
    rel = relax_first_order(small_pool.factors * d[None, :, None], N, "D", deadline=0.0)
    assert rel.status == "time_limit"
    assert rel.bound - 2 * np.log(d).sum() >= clarabel_optimum["D"].bound - 1e-9


def _broken_columns(*args, **kwargs):  # type: ignore[no-untyped-def]
    raise SolverError("broke")


def test_a_failing_conic_solver_is_followed_by_the_next(small_pool, monkeypatch) -> None:
    """Clarabel stopped with InsufficientProgress on the equal-weighting example; the
    relaxation then answers from SCS and names what failed (the E relaxation's own method
    failing first, so that the whole pool goes to the conic solvers)."""
    real = relaxation._conic_once

    def flaky(info, n, criterion, solver, time_limit_s):  # type: ignore[no-untyped-def]
        if solver == "CLARABEL":
            raise SolverError("ended insufficient_progress")
        return real(info, n, criterion, solver, time_limit_s)

    monkeypatch.setattr(relaxation, "_conic_once", flaky)
    monkeypatch.setattr(relaxation, "relax_e", _broken_columns)
    rel = relax(small_pool.factors, N, "E")
    assert rel.solver == "SCS" and rel.bound > 0
    assert rel.failures == (
        f"{relaxation.E_COLUMNS}: broke",
        "CLARABEL: ended insufficient_progress",
    )
    # The conic route for D is certified as well: SCS's moderate accuracy cannot overstate
    # the bound.
    exact = relax(small_pool.factors, N, "D")
    by_scs = relax(small_pool.factors, N, "D", solver="SCS")
    assert by_scs.bound >= exact.value - 1e-9


def test_every_solver_failing_names_each(small_pool, monkeypatch) -> None:
    def broken(info, n, criterion, solver, time_limit_s):  # type: ignore[no-untyped-def]
        raise SolverError(f"{solver} broke")

    monkeypatch.setattr(relaxation, "_conic_once", broken)
    monkeypatch.setattr(relaxation, "relax_e", _broken_columns)
    with pytest.raises(SolverError) as info:
        relax(small_pool.factors, N, "E")
    assert "CLARABEL: CLARABEL broke" in str(info.value) and "SCS: SCS broke" in str(info.value)


def _capped_simplex_points(size: int, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Random weights on the capped simplex, and exact designs (n ones)."""
    out = [capped_scale(rng.exponential(size=size) ** p, n) for p in (0.5, 1.0, 3.0)]
    for _ in range(3):
        w = np.zeros(size)
        w[rng.choice(size, n, replace=False)] = 1.0
        out.append(w)
    return out


def test_the_e_bound_holds_for_any_dual_matrix(small_pool) -> None:
    """lambda_min(M(w)) <= <Z, M(w)> <= the top-n sum, for every trace-one Z >= 0 and every
    w on the capped simplex: e_bound is a certificate whatever Z the solver returns."""
    rng = np.random.default_rng(5)
    info = small_pool.information
    for _ in range(5):
        a = rng.normal(size=(info.shape[1], 3))
        u, _ = relaxation.e_bound(info, a @ a.T, N)  # a rank-3 Z, scaled inside
        for w in _capped_simplex_points(len(info), N, rng):
            assert u >= np.linalg.eigvalsh(np.einsum("k,kij->ij", w, info))[0] * (1 - 1e-12)


def test_the_e_barrier_derivatives_match_finite_differences(small_pool) -> None:
    f = small_pool.factors[:40]
    f = f / np.sqrt(np.linalg.eigvalsh(small_pool.information[:40].sum(0))[0])  # lambda ~ 1
    size, k, r = f.shape
    bar = relaxation._EBarrier(np.transpose(f, (1, 0, 2)).reshape(k, size * r), k, r)
    w = np.random.default_rng(2).uniform(0.2, 0.8, size)
    t = 0.5 * np.linalg.eigvalsh(np.einsum("kab,kcb->ac", f * np.sqrt(w)[:, None, None], f))[0]
    mu, x, step = 0.3, np.r_[w, t], 1e-6
    g, h = bar.newton(w, t, mu)
    eye = np.eye(size + 1)
    fd_g = [
        (bar.merit(*_wt(x + step * e), mu) - bar.merit(*_wt(x - step * e), mu)) / 2 / step
        for e in eye
    ]
    fd_h = [
        (bar.newton(*_wt(x + step * e), mu)[0] - bar.newton(*_wt(x - step * e), mu)[0]) / 2 / step
        for e in eye
    ]
    assert np.allclose(g, fd_g, rtol=1e-6, atol=1e-8 * np.abs(g).max())
    assert np.allclose(h, np.array(fd_h).T, rtol=1e-5, atol=1e-6 * np.abs(h).max())


def _wt(x: np.ndarray) -> tuple[np.ndarray, float]:
    return x[:-1], float(x[-1])


@pytest.fixture(scope="module")
def clarabel_e(small_pool):
    return relax_conic(small_pool.information, N, "E", ("CLARABEL",))


def test_the_e_relaxation_meets_the_whole_pools_program_and_certifies_it(
    small_pool, clarabel_e
) -> None:
    """The working set's barrier with column generation against Clarabel on all 250 poses:
    the same optimum to its accuracy, a bound that is certified (no exact design beats it)
    and at least as tight."""
    ours = relax(small_pool.factors, N, "E")
    assert ours.solver == relaxation.E_COLUMNS and ours.status == "optimal"
    w = ours.weights
    assert w.sum() == pytest.approx(N, rel=1e-9) and np.all((w >= 0) & (w <= 1))
    assert ours.value == pytest.approx(
        np.linalg.eigvalsh(np.einsum("k,kij->ij", w, small_pool.information))[0], rel=1e-12
    )
    assert ours.value <= ours.bound <= ours.value * (1 + 1e-7)
    assert ours.bound >= clarabel_e.value * (1 - 1e-7)  # a bound of the conic optimum too
    # as tight as Clarabel's answer to its own accuracy; and that answer is no bound: the
    # weights found here reach more than it (16.3044359 against 16.3044316 on this pool)
    assert ours.bound <= clarabel_e.bound * (1 + 1e-6)
    assert ours.value >= clarabel_e.value


def test_an_e_relaxation_stopped_at_its_deadline_still_bounds(small_pool, clarabel_e) -> None:
    rel = relaxation.relax_e(small_pool.factors, N, deadline=0.0)
    assert rel.status == "time_limit"
    assert np.isfinite(rel.bound) and rel.bound >= clarabel_e.value * (1 - 1e-9)


def test_the_e_relaxation_falls_back_on_clarabel_for_the_working_set(
    small_pool, clarabel_e, monkeypatch
) -> None:
    """When the working set's barrier fails, each round's working set goes to Clarabel:
    the bound is still certified, and as tight."""

    def failing(*args: object, **kwargs: object) -> None:
        raise relaxation.SolverError("Newton's method failed")

    monkeypatch.setattr(relaxation, "_e_restricted_barrier", failing)
    rel = relaxation.relax_e(small_pool.factors, N)
    assert rel.status == "optimal" and rel.iterations == 0
    assert rel.bound >= clarabel_e.value * (1 - 1e-7)
    assert rel.value <= rel.bound <= rel.value * (1 + 1e-6)
