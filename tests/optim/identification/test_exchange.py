"""Greedy and best-swap exchange on low-rank pose information, against direct evaluation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from caldoe.optim.identification.design import pool, value
from caldoe.optim.identification.exchange import _Design, _swap_values, best_swap, greedy
from tests.optim.identification.conftest import thesis_model

CANDIDATES = np.random.default_rng(11).uniform(-np.pi, np.pi, (90, 6))
N = 8


@pytest.fixture(scope="module")
def scaled(pair):
    pl = pool(thesis_model(), pair, CANDIDATES)
    d = 1.0 / np.sqrt(np.einsum("kii->i", pl.information) / len(pl.joints))
    factors = pl.factors * d[None, :, None]
    return factors, factors @ np.swapaxes(factors, 1, 2), d**2


def _direct(info: np.ndarray, chosen, criterion: str, weight: np.ndarray) -> float:
    """The criterion recomputed from scratch (A with the diagonal weight)."""
    m = info[list(chosen)].sum(0)
    if criterion == "D":
        return float(value(m, "D"))
    return -float(np.trace(np.diag(weight) @ np.linalg.inv(m)))


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_swap_updates_equal_the_criterion_recomputed(scaled, criterion: str) -> None:
    factors, info, weight = scaled
    chosen = np.arange(N)
    des = _Design(factors, info[chosen].sum(0), criterion, np.sqrt(weight))
    sign = np.diag(np.r_[np.ones(3), -np.ones(3)])
    change = _swap_values(des, chosen, slice(0, len(factors)), criterion, sign)
    base = _direct(info, chosen, criterion, weight)
    for i, j in [(0, 20), (3, 55), (7, 89), (5, 40)]:
        swapped = chosen.copy()
        swapped[i] = j
        assert base + change[i, j] == pytest.approx(
            _direct(info, swapped, criterion, weight), rel=1e-9
        )


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_best_swap_ends_where_no_single_swap_improves(scaled, criterion: str) -> None:
    factors, info, weight = scaled
    start = np.arange(N)
    chosen, reached, converged = best_swap(factors, start, criterion, weight)
    assert converged and len(set(chosen.tolist())) == N
    assert reached == pytest.approx(_direct(info, chosen, criterion, weight), rel=1e-10)
    assert reached > _direct(info, start, criterion, weight)
    others = [j for j in range(len(factors)) if j not in set(chosen.tolist())]
    for i, j in itertools.product(range(N), others):
        trial = chosen.copy()
        trial[i] = j
        assert _direct(info, trial, criterion, weight) <= reached + 1e-9 * abs(reached)


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_greedy_adds_the_best_pose_each_time(scaled, criterion: str) -> None:
    factors, info, weight = scaled
    picks, done = greedy(factors, N, criterion, weight)
    assert done and len(set(picks.tolist())) == N
    k = info.shape[1]
    reg = 1e-8 * float(np.mean(np.einsum("kii->k", info))) / k * np.eye(k)
    m = reg.copy()
    for step, j in enumerate(picks):
        if criterion == "D":
            trial = np.linalg.slogdet(m + info)[1]
        else:
            trial = -np.einsum("kii->k", np.linalg.inv(m + info) * weight)
        trial[picks[:step]] = -np.inf
        assert trial[j] >= trial.max() - 1e-9 * abs(trial.max())
        m = m + info[j]


def test_the_screened_e_exchange_makes_the_exhaustive_ones_choices() -> None:
    """Rayleigh's bound only skips candidates that cannot win: on random low-rank pools the
    screened modified Fedorov exchange ends on the same design, with the same lambda_min,
    as the one that computes every candidate's eigenvalues."""
    from caldoe.optim.identification.exchange import fedorov_e

    rng = np.random.default_rng(11)

    def e(m: np.ndarray) -> np.ndarray:
        return value(m, "E")

    for trial in range(5):
        k, pool_size, n = 8, 300, 6
        factors = rng.standard_normal((pool_size, k, 3)) * rng.uniform(0.2, 3.0, (pool_size, 1, 1))
        info = factors @ np.swapaxes(factors, 1, 2)
        start = rng.choice(pool_size, n, replace=False)
        full, ok_full = fedorov_e(info, start, e)
        fast, ok_fast = fedorov_e(info, start, e, factors=factors)
        assert ok_full and ok_fast, trial
        assert sorted(full) == sorted(fast), trial
        assert float(e(info[fast].sum(axis=0))) == pytest.approx(float(e(info[full].sum(axis=0))))


def test_the_projected_bound_is_an_upper_bound_and_tighter_than_rayleighs() -> None:
    """Courant-Fischer: ``lambda_min(V^T A V) >= lambda_min(A)`` for orthonormal ``V``, and
    a larger subspace gives a smaller bound, down to the exact value when the subspace is
    the whole space."""
    from caldoe.optim.identification.exchange import projected_bounds

    rng = np.random.default_rng(5)
    k, r = 9, 3
    factors = rng.standard_normal((200, k, r)) * rng.uniform(0.1, 2.0, (200, 1, 1))
    info = factors @ np.swapaxes(factors, 1, 2)
    rest = info[:4].sum(axis=0) + 0.01 * np.eye(k)
    exact = np.linalg.eigvalsh(rest + info)[:, 0]
    previous = np.full(len(info), np.inf)
    for p in range(1, k + 1):
        bound = projected_bounds(factors, rest, p)
        assert np.all(bound >= exact - 1e-10), p
        assert np.all(bound <= previous + 1e-10), p
        previous = bound
    np.testing.assert_allclose(projected_bounds(factors, rest, k), exact, rtol=1e-10)
    w, v = np.linalg.eigh(rest)
    rayleigh = w[0] + np.einsum("i,kij,j->k", v[:, 0], info, v[:, 0])
    np.testing.assert_allclose(projected_bounds(factors, rest, 1), rayleigh, rtol=1e-10)


def test_the_screened_greedy_e_makes_the_exhaustive_ones_choices() -> None:
    from caldoe.optim.identification.exchange import greedy_e

    rng = np.random.default_rng(12)

    def e(m: np.ndarray) -> np.ndarray:
        return value(m, "E")

    for trial in range(5):
        factors = rng.standard_normal((300, 8, 3)) * rng.uniform(0.2, 3.0, (300, 1, 1))
        info = factors @ np.swapaxes(factors, 1, 2)
        full, _ = greedy_e(info, 7, e)
        fast, _ = greedy_e(info, 7, e, factors=factors)
        assert list(full) == list(fast), trial
