"""Seed 002 (Kotulski & Szczepanski 1992) reproduced by the core's region routines.

The unit tests build the 2R and 3R Jacobians by hand from seed 002 eqs. (13) and (31).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from caldoe.optim.errors import InvalidInput
from caldoe.optim.propagation.regions import (
    confidence_ellipsoid,
    moment_matched_radii,
    polytope_moments,
    zonotope_ellipsoid,
    zonotope_vertices,
)

L_MM = 1000.0
SIGMA = 0.01  # rad, seed 002 eq. (14)
P = 0.683


def jac_2r(theta1: float, theta2: float) -> np.ndarray:
    """d(X, Y)/d(theta1, theta2) of the planar 2R arm, seed 002 eq. (13)."""
    s1, s12 = math.sin(theta1), math.sin(theta1 + theta2)
    c1, c12 = math.cos(theta1), math.cos(theta1 + theta2)
    return L_MM * np.array([[-s1 - s12, -s12], [c1 + c12, c12]])


def jac_3r(t1: float, t2: float, t3: float) -> np.ndarray:
    """d(X, Y, Z)/d(theta1..3) of seed 002 eq. (31), by hand."""
    r = L_MM * (math.cos(t2) + math.cos(t2 + t3))
    dr2 = -L_MM * (math.sin(t2) + math.sin(t2 + t3))
    dr3 = -L_MM * math.sin(t2 + t3)
    return np.array(
        [
            [-r * math.sin(t1), dr2 * math.cos(t1), dr3 * math.cos(t1)],
            [0.0, L_MM * (math.cos(t2) + math.cos(t2 + t3)), L_MM * math.cos(t2 + t3)],
            [r * math.cos(t1), dr2 * math.sin(t1), dr3 * math.sin(t1)],
        ]
    )


def axis_angle_deg(axis: np.ndarray) -> float:
    """Angle of an axis line with the x-axis in [0, 90], degrees."""
    a = abs(math.degrees(math.atan2(axis[1], axis[0]))) % 180.0
    return min(a, 180.0 - a)


def test_example_1_analytic_with_paper_quantile() -> None:
    j = jac_2r(0.0, math.pi / 2)
    cov = j @ (SIGMA**2 * np.eye(2)) @ j.T
    np.testing.assert_allclose(cov, [[200.0, -100.0], [-100.0, 100.0]], atol=1e-9)  # eq. (16)
    ell = confidence_ellipsoid(cov, P, quantile=2.26)
    np.testing.assert_allclose(ell.radii, [24.32, 9.29], atol=0.005)  # eq. (18)
    assert axis_angle_deg(ell.axes[0]) == pytest.approx(31 + 43 / 60, abs=1 / 60)


def test_example_1_zonotope_with_paper_kappa() -> None:
    j = jac_2r(0.0, math.pi / 2)
    ell = zonotope_ellipsoid(j, SIGMA**2 * np.eye(2), P, kappa=1.43)
    np.testing.assert_allclose(ell.radii, [26.41, 10.09], atol=0.005)
    assert axis_angle_deg(ell.axes[0]) == pytest.approx(31 + 43 / 60, abs=1 / 60)


@pytest.mark.parametrize(
    ("theta2", "paper_analytic", "derived_analytic", "paper_zonotope", "angle"),
    [
        (3 * math.pi / 4, (17.49, 10.72), (16.133, 9.906), (17.51, 10.75), 27 + 22 / 60),
        (math.pi / 4, (30.56, 5.04), (31.166, 5.128), (33.83, 5.57), 62 + 37 / 60),
    ],
)
def test_examples_2_and_3(
    theta2: float,
    paper_analytic: tuple[float, float],
    derived_analytic: tuple[float, float],
    paper_zonotope: tuple[float, float],
    angle: float,
) -> None:
    """The paper's printed analytic radii for examples 2 and 3 do not follow from its own
    ellipse equations: with its covariance (printed correctly) and lambda^2 = 2.26 the radii
    are the ``derived_analytic`` values.  The shapes do follow: the analytic ellipse is
    similar to the polygon's (same a/b), at the angle printed.  Its polygon radii are
    reproduced."""
    j = jac_2r(0.0, theta2)
    cov = j @ (SIGMA**2 * np.eye(2)) @ j.T
    ell = confidence_ellipsoid(cov, P, quantile=2.26)
    np.testing.assert_allclose(ell.radii, derived_analytic, atol=0.001)
    assert not np.allclose(ell.radii, paper_analytic, atol=0.05)
    assert ell.radii[0] / ell.radii[1] == pytest.approx(
        paper_zonotope[0] / paper_zonotope[1], rel=3e-3
    )
    assert axis_angle_deg(ell.axes[0]) == pytest.approx(angle, abs=2 / 60)
    zon = zonotope_ellipsoid(j, SIGMA**2 * np.eye(2), P, kappa=1.43)
    np.testing.assert_allclose(zon.radii, paper_zonotope, atol=0.011)


def test_3r_arm_analytic_and_polyhedron() -> None:
    j = jac_3r(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(j, [[0, -L_MM, -L_MM], [0, L_MM, 0], [L_MM, 0, 0]], atol=1e-9)
    cov = j @ (SIGMA**2 * np.eye(3)) @ j.T
    ell = confidence_ellipsoid(cov, P, quantile=3.5)  # printed "0.35" in the paper
    np.testing.assert_allclose(sorted(ell.radii, reverse=True), [30.27, 18.71, 11.56], atol=0.005)
    zon = zonotope_ellipsoid(j, SIGMA**2 * np.eye(3), P, kappa=1.525)
    np.testing.assert_allclose(zon.radii, [31.11, 19.22, 11.88], atol=0.011)


def test_exact_quantiles_are_the_default() -> None:
    cov = np.diag([4.0, 1.0])
    ell = confidence_ellipsoid(cov, P)
    assert ell.quantile == pytest.approx(stats.chi2.ppf(P, 2))
    assert ell.quantile == pytest.approx(2.2977, abs=1e-3)  # not the paper's 2.26
    zon = zonotope_ellipsoid(np.eye(3), np.eye(3), P)
    assert zon.kappa == pytest.approx(math.sqrt(3) * P ** (1 / 3))


def test_ellipsoid_holds_its_probability() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + 0.1 * np.eye(3)
    ell = confidence_ellipsoid(cov, 0.9)
    x = rng.multivariate_normal(np.zeros(3), cov, size=200_000)
    local = x @ ell.axes.T / ell.radii
    assert np.mean(np.sum(local**2, axis=1) <= 1.0) == pytest.approx(0.9, abs=0.003)


def test_facet_enumeration_agrees_with_all_sign_patterns() -> None:
    rng = np.random.default_rng(1)
    for d in (2, 3):
        g = rng.normal(size=(d, 10))
        v_all, m_all = polytope_moments(zonotope_vertices(g, brute_force_limit=12))
        v_fac, m_fac = polytope_moments(zonotope_vertices(g, brute_force_limit=0))
        assert v_fac == pytest.approx(v_all, rel=1e-10)
        np.testing.assert_allclose(m_fac, m_all, rtol=1e-9)


def test_zonotope_volume_formula() -> None:
    """Volume of sum_i g_i[-1, 1] is 2^d sum over d-subsets of |det| (Shephard)."""
    import itertools

    rng = np.random.default_rng(2)
    g = rng.normal(size=(3, 6))
    vol, _ = polytope_moments(zonotope_vertices(g))
    exact = 8 * sum(abs(np.linalg.det(g[:, list(c)])) for c in itertools.combinations(range(6), 3))
    assert vol == pytest.approx(exact, rel=1e-10)


def test_moment_matching_recovers_an_ellipsoid() -> None:
    """A uniform ellipsoid's own moments give its radii back (eqs. 12 and 30)."""
    for radii in ([3.0, 1.0], [5.0, 2.0, 0.5]):
        r = np.array(radii)
        n = r.size
        vn = math.pi ** (n / 2) / math.gamma(n / 2 + 1)
        moments = vn * np.prod(r) * r**2 / (n + 2)
        np.testing.assert_allclose(moment_matched_radii(moments), r, rtol=1e-12)


def test_square_matches_the_paper_moments() -> None:
    """Example 1's parallelogram: J_x = d h^3/12 etc. with d = h = 2 l kappa sigma."""
    j = jac_2r(0.0, math.pi / 2) * 1.43 * SIGMA
    _, mom = polytope_moments(zonotope_vertices(j))
    w = np.linalg.eigvalsh(mom)
    np.testing.assert_allclose(w, [2.128e4, 14.599e4], rtol=2e-3)


def test_flat_polytope_keeps_its_plane() -> None:
    j = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    ell = zonotope_ellipsoid(j, np.eye(2), 0.5)
    assert ell.radii[-1] == 0.0
    assert abs(ell.axes[-1][2]) == pytest.approx(1.0)


@pytest.mark.parametrize("p", [0.0, 1.0, -0.1, float("nan")])
def test_bad_probability_is_refused(p: float) -> None:
    with pytest.raises(InvalidInput, match="probability"):
        confidence_ellipsoid(np.eye(2), p)
