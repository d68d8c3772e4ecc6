"""Chains, the error matrix and the presets (seed 003 II, IV.A; seed 002 eqs. 13, 31)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.kinematics import (
    KERMACK_INERTIA,
    Link,
    Robot,
    common_normal,
    dh_offset_and_length,
    error_matrix,
    preset,
)
from caldoe.optim.propagation import confidence_ellipsoid, zonotope_ellipsoid

RNG = np.random.default_rng(0)


def _random_links(convention: str, n: int = 6) -> tuple[Link, ...]:
    return tuple(
        Link(
            type="revolute" if RNG.random() < 0.8 else "prismatic",
            convention=convention,
            theta=RNG.uniform(-3, 3),
            d=RNG.uniform(-300, 300),
            a=RNG.uniform(-500, 500),
            alpha=RNG.uniform(-3, 3),
        )
        for _ in range(n)
    )


def test_standard_and_skew_links_agree_when_gamma_is_zero() -> None:
    for _ in range(20):
        links = _random_links("dh")
        std = Robot(links)
        mod = Robot(tuple(Link(**{**vars(k), "convention": "skew"}) for k in links))
        q = RNG.uniform(-3, 3, 6)
        np.testing.assert_allclose(mod.fk(q), std.fk(q), atol=1e-9)


#: Franka Emika Panda, Craig's modified DH (alpha_{i-1} deg, a_{i-1} mm, d_i mm), as
#: Franka's documentation prints it; the flange is 107 mm along z7.
PANDA_CRAIG = [
    (0, 0, 333),
    (-90, 0, 0),
    (90, 0, 316),
    (90, 82.5, 0),
    (-90, -82.5, 384),
    (90, 0, 0),
    (90, 88, 0),
]


def _panda(convention_rows: list[dict[str, float]], tool: np.ndarray) -> Robot:
    from caldoe.optim.studies.robot_input import robot_from

    return robot_from({"links": convention_rows, "tool": tool.tolist()}, None)


def test_a_craig_table_gives_the_fk_of_its_standard_dh_equivalent() -> None:
    """Panda's Craig table, typed as a user would, against its standard-DH rewrite: each
    standard link i carries Craig's theta_i, d_i and the next row's a_i, alpha_i (Tx(a)
    and Rx(alpha) commute), the first row's alpha_0 = a_0 = 0 leaves no base offset, and
    the last link none.  At zero joints the flange is at (88, 0, 926) mm, pointing down."""
    flange = np.eye(4)
    flange[2, 3] = 107.0
    craig = _panda(
        [{"convention": "craig", "alpha": al, "a": a, "d": d} for al, a, d in PANDA_CRAIG], flange
    )
    nxt = PANDA_CRAIG[1:] + [(0, 0, 0)]
    std = _panda(
        [
            {"convention": "dh", "d": d, "a": nxt[i][1], "alpha": nxt[i][0]}
            for i, (_, _, d) in enumerate(PANDA_CRAIG)
        ],
        flange,
    )
    zero = craig.fk(np.zeros(7))
    np.testing.assert_allclose(zero[:3, 3], [88.0, 0.0, 926.0], atol=1e-9)
    np.testing.assert_allclose(zero[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    for q in RNG.uniform(-math.pi, math.pi, (50, 7)):
        np.testing.assert_allclose(craig.fk(q), std.fk(q), atol=1e-9)
    # the same table read as standard DH (what "modified" silently did) is far off
    wrong = _panda(
        [{"convention": "dh", "alpha": al, "a": a, "d": d} for al, a, d in PANDA_CRAIG], flange
    )
    assert np.linalg.norm(wrong.fk(np.zeros(7))[:3, 3] - zero[:3, 3]) > 100.0


def test_nearly_parallel_axes_dh_offset_explodes_skew_link_stays_on_the_link() -> None:
    """Seed 003 II.A-II.C (after Mooring 1983): joint 2 sits on a 500 mm link, 100 mm up,
    its axis tilted by eps towards joint 1's.  The skew link describes it with
    d = 100, a = 500 and a skew gamma = -eps; the standard DH parameters of the same two
    axes put the frame where they meet, d = 100 + 500 cot(eps), unbounded as eps -> 0."""
    offsets = []
    for eps in (1e-2, 1e-3, 1e-4, 1e-5):
        link = Robot((Link(convention="skew", d=100.0, a=500.0, gamma=-eps),))
        t = link.fk([0.0])
        d_dh, a_dh = dh_offset_and_length(np.zeros(3), [0, 0, 1], t[:3, 3], t[:3, 2])
        offsets.append(d_dh)
        assert d_dh == pytest.approx(100.0 + 500.0 / math.tan(eps), rel=1e-6)
        assert a_dh == pytest.approx(0.0, abs=1e-6 * d_dh)  # the axes intersect
        np.testing.assert_allclose(t[:3, 3], [500.0, 0.0, 100.0], atol=1e-9)  # on the link
    ratios = np.array(offsets[1:]) / np.array(offsets[:-1])
    np.testing.assert_allclose(ratios, 10.0, rtol=0.02)  # |d| ~ 1 / eps
    assert offsets[-1] > 1e7


def test_common_normal_of_skew_lines() -> None:
    cn = common_normal([0, 0, 0], [1, 0, 0], [0, 5, 3], [0, 0, 1])
    assert cn.length == pytest.approx(5.0)
    np.testing.assert_allclose(cn.foot1, [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cn.foot2, [0, 5, 0], atol=1e-12)
    with pytest.raises(InvalidInput, match="parallel"):
        common_normal([0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0])


@pytest.mark.parametrize("convention", ["dh", "craig", "skew"])
def test_error_matrix_matches_finite_differences(convention: str) -> None:
    robot = Robot(_random_links(convention))
    q = RNG.uniform(-3, 3, robot.dof)
    dp = RNG.normal(0, 1e-6, 5 * robot.dof) * np.tile([1, 1000, 1000, 1, 1], robot.dof)
    err = error_matrix(robot, q, dp)
    p0 = robot.nominal_parameters
    fd = (robot.fk(q, p0 + dp) - robot.fk(q, p0 - dp)) / 2
    np.testing.assert_allclose(err.matrix, fd, atol=1e-9 * max(1.0, np.abs(fd).max()) + 1e-12)


KERMACK = preset("kermack_3dof")
A2, A3 = 457.2, 431.8


@pytest.mark.parametrize(
    ("param", "expected"),
    [
        ("a", lambda q, dx: abs(dx)),
        ("d", lambda q, dx: abs(dx)),
        ("alpha", lambda q, dx: abs(A3 * math.sin(q[2]) * dx)),
        ("gamma", lambda q, dx: abs(A3 * math.cos(q[2]) * dx)),
        ("theta", lambda q, dx: math.sqrt(A2**2 + A3**2 + 2 * A2 * A3 * math.cos(q[2])) * abs(dx)),
    ],
)
def test_seed003_closed_forms_for_link2_misalignments(param: str, expected) -> None:  # type: ignore[no-untyped-def]
    """Seed 003 IV.A: single misalignments of link 2 of the three-link arm."""
    idx = 5 * 1 + ("theta", "d", "a", "alpha", "gamma").index(param)
    for _ in range(200):
        q = RNG.uniform(-math.pi, math.pi, 3)
        dx = RNG.uniform(-1e-3, 1e-3) * (1000 if param in ("a", "d") else 1)
        dp = np.zeros(15)
        dp[idx] = dx
        got = error_matrix(KERMACK, q, dp).position_norm
        assert got == pytest.approx(expected(q, dx), rel=1e-9, abs=1e-12)


def test_orientation_error_of_a_twist() -> None:
    """A twist error of link 1 turns the tool by exactly that angle."""
    dp = np.zeros(15)
    dp[3] = 1e-4
    err = error_matrix(KERMACK, [0.3, -0.4, 1.1], dp)
    assert err.angle == pytest.approx(1e-4, rel=1e-9)
    assert err.shares[3] == pytest.approx(err.position_norm, rel=1e-12)


def test_kermack_table_b1() -> None:
    assert [k.a for k in KERMACK.links] == [0.0, 457.2, 431.8]
    assert KERMACK.links[0].alpha == pytest.approx(math.pi / 2)
    assert [i.mass for i in KERMACK_INERTIA] == [4.51, 15.91, 11.36]


def test_seed002_arms_give_the_paper_jacobians_and_ellipses() -> None:
    """The presets reproduce eq. (13) and (31) and so seed 002's examples."""
    planar = preset("planar_2r")
    j = planar.jacobian([0.0, math.pi / 2])[:2]
    np.testing.assert_allclose(j, [[-1000, -1000], [1000, 0]], atol=1e-9)
    cov = j @ (1e-4 * np.eye(2)) @ j.T
    np.testing.assert_allclose(
        confidence_ellipsoid(cov, 0.683, 2.26).radii, [24.32, 9.29], atol=0.005
    )
    spatial = preset("spatial_3r")
    j3 = spatial.jacobian([0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(j3, [[0, -1000, -1000], [0, 1000, 0], [1000, 0, 0]], atol=1e-9)
    z = zonotope_ellipsoid(j3, 1e-4 * np.eye(3), 0.683, kappa=1.525)
    np.testing.assert_allclose(z.radii, [31.11, 19.22, 11.88], atol=0.011)
    for q in RNG.uniform(-3, 3, (50, 3)):  # eq. (31) itself
        t1, t2, t3 = q
        r = 1000 * (math.cos(t2) + math.cos(t2 + t3))
        np.testing.assert_allclose(
            spatial.fk(q)[:3, 3],
            [r * math.cos(t1), 1000 * (math.sin(t2) + math.sin(t2 + t3)), r * math.sin(t1)],
            atol=1e-9,
        )


def test_vectorized_positions_match_single_poses() -> None:
    qs = RNG.uniform(-3, 3, (100, 3))
    many = KERMACK.fk_many(qs)
    np.testing.assert_allclose(many, [KERMACK.fk(q)[:3, 3] for q in qs], atol=1e-9)


def test_vectorized_transforms_match_single_poses_and_refuse_nan() -> None:
    """Rotation and position, not their transposes (the mapped call returns each sample's
    matrix column-major)."""
    puma = preset("puma560_thesis")
    qs = RNG.uniform(-3, 3, (50, puma.dof))
    np.testing.assert_allclose(puma.fk_transforms(qs), [puma.fk(q) for q in qs], atol=1e-9)
    qs[7, 2] = np.nan
    with pytest.raises(InvalidInput, match="finite"):
        puma.fk_transforms(qs)


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Link(type="spherical"), "robot.links.type"),
        (lambda: Link(convention="modified"), "robot.links.convention"),
        (lambda: Link(a=float("nan")), "robot.links.a"),
        (lambda: Robot(()), "robot.links"),
        (lambda: Robot((Link(),), base=np.ones((4, 4))), "robot.base"),
        (lambda: preset("puma9000"), "robot"),
        (lambda: KERMACK.fk([0.0, 1.0]), "joints"),
    ],
)
def test_bad_robots_are_refused(build, field: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidInput) as info:
        build()
    assert info.value.field == field


def _printed_a(j: int, t: float) -> np.ndarray:
    """The A-matrices printed after seed 001 Fig. 3.5 (a1, a2, d1, d2, d3 of Fig. 5.10)."""
    c, s = math.cos(t), math.sin(t)
    a1, a2, d1, d2, d3 = 432.0, -20.3, 149.1, 432.0, 57.1
    m = {
        1: [[c, 0, -s, 0], [s, 0, c, 0], [0, -1, 0, 0]],
        2: [[c, s, 0, a1 * c], [s, -c, 0, a1 * s], [0, 0, -1, d1]],
        3: [[c, 0, s, a2 * c], [s, 0, -c, a2 * s], [0, 1, 0, 0]],
        4: [[c, 0, -s, 0], [s, 0, c, 0], [0, -1, 0, d2]],
        5: [[c, 0, s, 0], [s, 0, -c, 0], [0, 1, 0, 0]],
        6: [[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, d3]],
    }[j]
    return np.array([*m, [0, 0, 0, 1]], dtype=float)


def test_puma560_thesis_matches_the_printed_a_matrices_and_ready_position() -> None:
    from caldoe.optim.kinematics import PUMA_READY, puma_tool

    puma = preset("puma560_thesis")
    for _ in range(20):
        q = RNG.uniform(-math.pi, math.pi, 6)
        expected = np.eye(4)
        for j in range(6):
            expected = expected @ _printed_a(j + 1, q[j])
        np.testing.assert_allclose(puma.fk(q), expected @ puma_tool(), atol=1e-9)
    # READY: joint axes 1, 4, 6 vertical, 2, 3, 5 horizontal
    q = np.radians(PUMA_READY)
    t = np.eye(4)
    axes = [t[:3, 2]]
    for j in range(5):
        t = t @ _printed_a(j + 1, q[j])
        axes.append(t[:3, 2])
    vertical = [abs(a[2]) > 1 - 1e-12 for a in axes]
    assert vertical == [True, False, False, True, False, True]
