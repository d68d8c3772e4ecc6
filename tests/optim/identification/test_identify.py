"""Identification (thesis 6.2-6.4): Fig. 6.4, Monte Carlo, identifiability."""

from __future__ import annotations

import numpy as np
import pytest

from caldoe.optim.identification import identify, observability, predicted_covariance, whitener
from tests.optim.identification.conftest import FIG_6_4, fig_6_4_joints, thesis_model

#: Fig. 6.4's X_e equations: coefficients of d3, d2, a2, d1, a1, X_c1, Y_t, X_t, and X_e.
PRINTED = np.array(
    [
        [0.27, 0.17, -0.04, 0.99, 0.17, 1.00, -0.15, 0.95, 1065.95],
        [0.46, 0.20, -0.04, 0.98, 0.19, 1.00, -0.05, 0.89, 1059.01],
        [0.62, 0.16, 0.01, 0.99, 0.11, 1.00, 0.39, 0.69, 895.69],
        [-0.18, 0.08, 0.12, 0.99, 0.13, 1.00, 0.88, 0.44, 681.62],
        [-0.05, 0.04, -0.11, 0.99, 0.11, 1.00, 0.66, 0.75, 867.31],
        [0.88, -0.04, -0.22, 0.98, 0.18, 1.00, 0.25, 0.40, 641.34],
        [0.67, 0.18, -0.03, 0.98, 0.18, 1.00, -0.30, 0.67, 897.21],
        [0.53, 0.01, -0.13, 0.99, 0.07, 1.00, 0.52, 0.66, 800.34],
    ]
)


def test_the_linear_model_is_the_printed_coefficient_table() -> None:
    """Eq. 6.6's coefficients A_k at the eight poses, to the printed two decimals; with the
    thesis's recovered values (Y_t = 50, X_t = 700, X_c1 = 99.78, ...) the X_e column is
    reproduced within 0.02 mm on five rows and 0.35 mm on the other three (the thesis's own
    rounding of angles and coefficients)."""
    model = thesis_model(("d6", "d4", "a3", "d2", "a2", "X_c1", "Y_t", "X_t"))
    jac = model.jacobians(fig_6_4_joints())[:, 0, :]
    assert np.abs(jac - PRINTED[:, :8]).max() < 0.01
    thesis_values = np.array([57.13, 431.99, 20.32, 149.31, 432.04, 99.78, 50.0, 700.0])
    off = np.sort(np.abs(jac @ thesis_values - PRINTED[:, 8]))
    assert off[:5].max() < 0.02 and off.max() < 0.35


def test_fig_6_4_positions_give_the_nominal_parameters_back(pair) -> None:
    model = thesis_model()
    q = fig_6_4_joints()
    points = model.positions(q)
    assert pair.visibility(points).all()
    start = model.nominal + np.linspace(-3.0, 3.0, len(model.identify))
    r = identify(model, q, points, pair.covariances(points), start=start)
    assert r.status == "identified"
    assert np.abs(r.estimates - model.nominal).max() < 1e-6  # acceptance: 0.01 mm
    assert r.residual_rms_mm < 1e-9


def test_monte_carlo_spread_matches_the_predicted_covariance(pair) -> None:
    """2,000 identifications from simulated theodolite readings (and a baseline drawn for
    each), weighted by the joint covariance: their spread is the predicted one within 5 %."""
    model = thesis_model()
    q = fig_6_4_joints()
    points = model.positions(q)
    full = pair.joint_covariance(points)
    jac = model.jacobians(q).reshape(3 * len(q), -1)
    predicted = predicted_covariance(jac, full)
    rng = np.random.default_rng(11)
    draws = pair.simulate(points, rng, 2000)
    est = np.array([identify(model, q, d, full).estimates for d in draws])
    ratio = est.std(axis=0, ddof=1) / np.sqrt(np.diag(predicted))
    assert np.all(np.abs(ratio - 1.0) < 0.05), ratio
    assert np.abs(est.mean(axis=0) - model.nominal).max() < 4 * np.sqrt(
        np.diag(predicted).max() / 2000
    )


def test_an_inseparable_pair_is_named_and_the_base_set_identified(pair) -> None:
    """Z_t moves the tool along the flange axis exactly as d3 (this chain's d6) does."""
    model = thesis_model(("d2", "d4", "d6", "a2", "a3", "Z_t", "X_c1"))
    q = fig_6_4_joints()
    points = model.positions(q) + np.array([0.2, -0.1, 0.05])
    r = identify(model, q, points, pair.covariances(points))
    assert r.status == "rank_deficient" and r.identifiability.rank == 6
    (combo,) = r.identifiability.combinations
    assert {combo.dependent, *combo.base} == {"d6", "Z_t"}
    assert abs(abs(combo.coefficients[0]) - 1.0) < 1e-9
    assert "inseparable" in combo.describe()
    dep = r.names.index(combo.dependent)
    assert r.estimates[dep] == model.nominal[dep] and r.std[dep] == 0.0
    assert np.all(np.isfinite(r.estimates)) and r.residual_rms_mm < 1.0


def test_observability_indices_are_consistent(pair) -> None:
    model = thesis_model()
    q = fig_6_4_joints()
    points = model.positions(q)
    w = whitener(pair.covariances(points), len(q))
    jw = w @ model.jacobians(q).reshape(3 * len(q), -1)
    o = observability(jw, model.identify, len(q))
    assert o["O2"] == pytest.approx(1.0 / o["condition_number"])
    assert o["O4"] == pytest.approx(o["O3"] * o["O2"])
    assert 0 < o["O5"] <= o["O3"] and o["O1"] > 0
    # Dropping poses cannot make the minimum singular value grow.
    half = observability(jw[:12], model.identify, 4)
    assert half["O3"] <= o["O3"] + 1e-12
    assert FIG_6_4.shape == (8, 6)


def test_nonlinear_parameters_by_gauss_newton(pair) -> None:
    """Twists, skews and joint offsets enter nonlinearly; from 24 random poses and exact
    points Gauss-Newton finds them from the nominal start to 1e-9."""
    names = ("alpha3", "gamma3", "theta4", "a3", "d4", "X_c1", "Y_c1", "Z_c1", "dtheta_z")
    model = thesis_model(names)
    rng = np.random.default_rng(2)
    q = rng.uniform(-np.pi, np.pi, (200, 6))
    q = q[pair.visibility(model.positions(q))][:24]
    truth = model.nominal + np.array([2e-3, -1.5e-3, 3e-3, 0.8, -0.5, 1.0, -2.0, 0.5, 1e-3])
    points = model.positions(q, truth)
    r = identify(model, q, points, pair.covariances(points))
    assert r.status == "identified" and 2 < r.iterations < 10
    assert r.estimates == pytest.approx(truth, abs=1e-9)


def test_the_structured_whiteners_whiten_as_the_dense_factor_does() -> None:
    """Per pose: a sparse block-diagonal ``L^-1``, the full covariance's own factor.  With a
    shared part ``U U^T``: ``W C W^T = I`` and ``W^T W = C^-1`` (the least squares' steps,
    chi-square and singular values only need that), at O(N) instead of O(N^3)."""
    import scipy.linalg

    from caldoe.optim.identification import SharedCovariance

    rng = np.random.default_rng(5)
    a = rng.normal(size=(7, 3, 3))
    per_pose = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(3)
    block = scipy.linalg.block_diag(*per_pose)
    sparse = whitener(per_pose, 7)
    dense = whitener(block, 7)
    assert isinstance(dense, np.ndarray) and not isinstance(sparse, np.ndarray)
    assert sparse.blocks.nnz == 7 * 6  # the lower triangles
    np.testing.assert_allclose(sparse.toarray(), dense, rtol=1e-12, atol=1e-12)
    x = rng.normal(size=(21, 4))
    np.testing.assert_allclose(sparse @ x, dense @ x, rtol=1e-12, atol=1e-12)
    shared = rng.normal(size=(21, 2)) * 3.0
    cov = SharedCovariance(per_pose, shared)
    full = block + shared @ shared.T
    np.testing.assert_allclose(cov.dense(), full, rtol=1e-14)
    for i, b in enumerate(cov.blocks()):  # each point's marginal: its diagonal block
        np.testing.assert_allclose(b, full[3 * i : 3 * i + 3, 3 * i : 3 * i + 3], rtol=1e-14)
    w = whitener(cov, 7)
    wd = w.toarray()
    np.testing.assert_allclose(wd @ full @ wd.T, np.eye(21), atol=1e-10)
    np.testing.assert_allclose(wd.T @ wd, np.linalg.inv(full), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(w @ x[:, 0], wd @ x[:, 0], rtol=1e-12, atol=1e-12)
