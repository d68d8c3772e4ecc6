"""link_parameters (thesis 4.3.2, 5.3.2, A.3, B.5-B.6) on the PUMA 560 in READY."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from caldoe.optim.analysis import analyze, linearize, resolve_setup, setup_vector, structure
from caldoe.optim.chain import given
from caldoe.optim.design import DesignSettings, Objective, optimize
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.least_squares import solve_batch
from caldoe.optim.studies import LINK_PARAMETERS, POINT, PRECALIBRATION
from caldoe.optim.studies.base import build
from caldoe.optim.studies.link_parameters import JOINTS, from_points

DEG = math.pi / 180
B0 = np.array([1609.9, -1.489 * DEG, 1.356 * DEG])
#: Thesis 5.3's computed joint centres in R_f (mm), printed above Fig. 5.10 (Y_c2, Y_c3 are
#: not printed).  Axes 2 and 3 are parallel (along Y at READY), so a1, the distance
#: between them, is the X-Z distance of their centres.
CENTRE_2 = {"X": 474.7, "Z": 184.9}
CENTRE_3 = {"X": 474.0, "Z": -247.1}
A1_FROM_CENTRES = math.hypot(CENTRE_2["X"] - CENTRE_3["X"], CENTRE_2["Z"] - CENTRE_3["Z"])
#: Fig. 5.10's deviations, as errors of the chain (a1, a2, d1, d2, d3 are the chain's
#: a2, a3, d2, d4, d6) and of three twists.  Fig. 5.10 prints a1 = 431.0 "estimated", but
#: the thesis's own centres give 432.0 (A1_FROM_CENTRES): the printed 431.0 is a misprint
#: (issue 16, defect 10), so a1's deviation is derived from the centres; the others have
#: no printed centres and are the table's.
FIG_5_10 = {"a2": A1_FROM_CENTRES - 432.0, "a3": -9.4, "d2": 5.4, "d4": 0.2, "d6": -0.7,
            "alpha2": 0.143, "alpha3": -0.107, "alpha4": -0.152}  # fmt: skip
LINKS = ("a1", "a2", "d1", "d2", "d3")


@pytest.fixture(scope="module")
def pre():  # type: ignore[no-untyped-def]
    return analyze(PRECALIBRATION)


def _values(a) -> dict[str, float]:  # type: ignore[no-untyped-def]
    return {e.name: e.value for e in a.estimates}


def test_the_thesis_values_nominal_and_as_measured(pre) -> None:  # type: ignore[no-untyped-def]
    nominal = _values(analyze(LINK_PARAMETERS, inputs=pre.source))
    assert [nominal[k] for k in LINKS] == pytest.approx([432.0, 20.3, 149.1, 432.0, 57.1])
    measured = _values(
        analyze(LINK_PARAMETERS, inputs=pre.source, options={"misalignments": FIG_5_10})
    )
    # Fig. 5.10, "estimated": a2 -29.7, d1 154.5, d2 432.2, d3 56.4; a1 from the centres
    # (432.0), not the printed 431.0
    assert abs(A1_FROM_CENTRES - 432.0) < 0.001
    assert [measured[k] for k in LINKS] == pytest.approx(
        [A1_FROM_CENTRES, 29.7, 154.5, 432.2, 56.4], abs=0.05
    )


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_round_trip_both_estimators(seed: int) -> None:
    """Exact readings of a PUMA with random Fig. 5.10-sized misalignments (skews too) give
    its axes' centres, lengths and offsets back, closed form and least squares."""
    rng = np.random.default_rng(seed)
    names = [f"{k}{j}" for j in range(1, 7) for k in ("a", "d")] + [
        f"{k}{j}" for j in range(1, 7) for k in ("alpha", "gamma", "theta")
    ]
    mis = {n: float(rng.uniform(-1, 1) if n[0] in "ad" else rng.uniform(-0.3, 0.3)) for n in names}
    built = structure(LINK_PARAMETERS, Instrument(), {"misalignments": mis})
    rows = []
    while len(rows) < 40:
        setup = {"X_c1": rng.uniform(0, 1600), "Y_c1": rng.uniform(2200, 4000),
                 "Z_c1": rng.uniform(-900, 0), "sweep": rng.uniform(30, 90),
                 **{f"R_{j}": rng.uniform(150, 1200) for j in range(1, 7)}}  # fmt: skip
        s = setup_vector(LINK_PARAMETERS, resolve_setup(LINK_PARAMETERS, setup))
        if np.all(np.asarray(built.domain(s, B0).full()) > 0):
            rows.append(np.asarray(built.truth(s, B0).full()).ravel())
    u, b = np.array(rows), np.tile(B0, (len(rows), 1))
    truth = evaluate_rows(built.from_unknowns, u, b)[0]
    m = evaluate_rows(built.forward, u, b)[0]
    q = evaluate_rows(built.closed_form, m, b)[0]
    assert np.abs(q / truth - 1).max() < 1e-9
    w = np.diag(1 / np.where(np.array(built.angular_observations), 1.5e-5, 1.0) ** 2)
    start = u * (1 + rng.uniform(-1e-3, 1e-3, u.shape))
    res = solve_batch(
        built.forward, built.forward_jacobian, m, b, start, w, np.array(built.angular_observations)
    )
    assert res.converged.all()
    q_ls = evaluate_rows(built.from_unknowns, res.u, b)[0]
    assert np.abs(q_ls / truth - 1).max() < 1e-9


def test_sensitivities_match_central_differences(pre) -> None:  # type: ignore[no-untyped-def]
    inst = Instrument()
    built = structure(LINK_PARAMETERS, inst, {"misalignments": FIG_5_10})
    s = setup_vector(LINK_PARAMETERS, resolve_setup(LINK_PARAMETERS, None))
    cf = linearize(built, s, inst, pre.source, "closed_form")
    ls = linearize(built, s, inst, pre.source, "least_squares")
    m0 = cf.own.values
    h = np.full(m0.size, 1e-7)
    rows = np.vstack([m0 + np.diag(h), m0 - np.diag(h)])
    b = np.tile(pre.source.values, (rows.shape[0], 1))
    q = evaluate_rows(built.closed_form, rows, b)[0][:, :5]
    fd = ((q[: m0.size] - q[m0.size :]) / (2 * h[:, None])).T
    scale = np.abs(fd).max()
    np.testing.assert_allclose(cf.jacobian[:5, -m0.size :], fd, atol=1e-5 * scale)
    # least squares is at least as precise (Gauss-Markov) over its own readings
    own = np.diag(cf.own.standard_uncertainties**2)
    n_own = m0.size
    var_cf = np.einsum("ij,jk,ik->i", cf.jacobian[:5, -n_own:], own, cf.jacobian[:5, -n_own:])
    var_ls = np.einsum("ij,jk,ik->i", ls.jacobian[:5, -n_own:], own, ls.jacobian[:5, -n_own:])
    assert np.all(var_ls <= var_cf * (1 + 1e-9))


@pytest.mark.parametrize(
    ("estimator", "draws"), [("closed_form", 100_000), ("least_squares", 6_000)]
)
def test_monte_carlo_agrees_with_first_order(estimator: str, draws: int) -> None:
    """Draws of every raw reading, pre-calibration included, through the real estimators.

    Least squares fits 63 unknowns per draw (100,000 draws took seven minutes and 12 GB),
    so it gets fewer draws and a tolerance that follows from their number: an allowance of
    0.02 for the linearisation, plus four standard errors of a sample standard deviation's
    ratio, 1 / sqrt(2 (N - 1)) (0.033 at 100,000 draws, 0.057 at 6,000; seeds 5 and 6 at
    6,000 land within 0.017 of one, so a covariance 6 % off still fails).
    """
    pre = analyze(PRECALIBRATION, estimator=estimator)
    a = analyze(
        LINK_PARAMETERS,
        inputs=pre.source,
        estimator=estimator,
        options={"misalignments": FIG_5_10},
        monte_carlo=(draws, 5),
    )
    tol = 0.02 + 4.0 / np.sqrt(2.0 * (draws - 1))
    for name in LINKS:
        assert a.monte_carlo.std_ratio[name] == pytest.approx(1.0, abs=tol), name


def test_the_shared_baseline_matters_and_monte_carlo_sides_with_it(pre) -> None:  # type: ignore[no-untyped-def]
    """Every point shares L, gamma1, gamma2.  Treating the triangulated points' errors as
    independent (each with its own full covariance) misjudges a1 and d2; the Monte Carlo of
    the real estimators agrees with the chained covariance."""
    inst = Instrument()
    built = structure(LINK_PARAMETERS, inst, {"misalignments": FIG_5_10})
    a = analyze(
        LINK_PARAMETERS,
        inputs=pre.source,
        options={"misalignments": FIG_5_10},
        monte_carlo=(50_000, 6),
    )
    s = setup_vector(LINK_PARAMETERS, resolve_setup(LINK_PARAMETERS, None))
    m0 = np.asarray(built.readings(s, pre.source.values).full()).ravel()
    idx = [12 * j + 4 * k for j in range(JOINTS) for k in range(3)] + [12 * JOINTS]
    pts = [ca.SX.sym(f"p{i}", 3) for i in range(len(idx))]
    q = from_points(pts)[:5]
    g = ca.Function("g", pts, [ca.jacobian(q, ca.vertcat(*pts))])
    point_built = build(POINT)
    point_cov = []
    for i in idx:
        p = analyze(
            POINT,
            setup=dict(
                zip("XYZ", point_built.closed_form(m0[i : i + 3], pre.source.values).full().ravel())
            ),
            inputs=pre.source,
        )
        point_cov.append(p.covariance)
    args = [point_built.closed_form(m0[i : i + 3], pre.source.values) for i in idx]
    gq = np.asarray(g(*args))
    block = np.zeros((3 * len(idx), 3 * len(idx)))
    for i, c in enumerate(point_cov):
        block[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = c
    independent = np.sqrt(np.diag(gq @ block @ gq.T))
    chained = np.array([a.estimate(n).standard_uncertainty for n in LINKS])
    mc = np.array([a.monte_carlo.std_ratio[n] for n in LINKS]) * chained
    assert np.max(np.abs(independent / chained - 1)) > 0.15
    assert np.all(np.abs(mc / chained - 1) < 0.03)


def test_errors_flatten_beyond_half_a_metre() -> None:
    """Fig. 5.8-5.9: the link-parameter errors fall with the radius R, and change little
    beyond about 500 mm.  That holds with an accurate baseline; with the thesis lab's
    pre-calibration errors the baseline's distortion of space grows with the points'
    spread and the errors rise again past 300-500 mm (see the study's docs)."""
    base = given(["L", "gamma1", "gamma2"], ["mm", "deg", "deg"], [1609.9, -1.489, 1.356],
                 np.diag([0.01, 0.0005, 0.0005]) ** 2)  # fmt: skip
    total = {}
    for r in (100, 300, 500, 800):
        a = analyze(LINK_PARAMETERS, setup={f"R_{j}": r for j in range(1, 7)}, inputs=base)
        total[r] = sum(a.estimate(n).worst_case for n in LINKS)
    assert total[100] > total[300] > total[500]
    assert total[500] < 0.8 * total[100]
    assert abs(total[800] / total[500] - 1) < 0.1


def test_optimize_is_optimal_and_no_worse_than_a_grid(pre) -> None:  # type: ignore[no-untyped-def]
    free = ["Y_c1", "R_2", "sweep"]
    bounds = {"Y_c1": (2200, 3500), "R_2": (200, 1000), "sweep": (30, 90)}
    obj = Objective(weights=dict.fromkeys(LINKS, 1.0))
    res = optimize(
        LINK_PARAMETERS, inputs=pre.source, free=free, bounds=bounds, objective=obj,
        settings=DesignSettings(starts=3),
    )  # fmt: skip
    assert res.status == "optimal"
    best = np.inf
    for y in np.linspace(2200, 3500, 5):
        for r in np.linspace(200, 1000, 5):
            for sw in np.linspace(30, 90, 5):
                a = analyze(LINK_PARAMETERS, setup={"Y_c1": y, "R_2": r, "sweep": sw},
                            inputs=pre.source)  # fmt: skip
                if any("lab constraint" in w for w in a.warnings):
                    continue
                best = min(best, sum(a.estimate(n).worst_case ** 2 for n in LINKS))
    assert res.objective_value <= best * (1 + 1e-6)
