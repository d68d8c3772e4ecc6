"""The network adjustment against independent solutions: the point study, scipy's least
squares, a dense inverse, the pseudo-inverse, and finite differences."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from scipy.optimize import least_squares

from caldoe.optim.analysis import analyze
from caldoe.optim.chain import given
from caldoe.optim.errors import InvalidInput
from caldoe.optim.fastcall import evaluate_rows
from caldoe.optim.instruments import Instrument
from caldoe.optim.instruments.polar import PolarInstrument, polar_function
from caldoe.optim.networks.adjustment import _apply, measured_values, solve
from caldoe.optim.networks.datum import helmert_directions
from caldoe.optim.networks.layout import bounds, layout_of, linearize
from caldoe.optim.networks.model import Datum, Network, Observation, Station, Target
from caldoe.optim.networks.reliability import SignificanceLevels, reliability, worst_cases
from caldoe.optim.studies import POINT
from tests.optim.networks.nets import ALL, exact_readings, measured, tracker_network


def dense_normal(sol) -> np.ndarray:  # noqa: ANN001 - a Solution
    """``A^T W A`` of the unknowns (blocks, small) as one dense matrix."""
    a = dense_design(sol.rows, sol.layout)
    return a.T @ (a / sol.std[:, None] ** 2)


def dense_design(rows, lay) -> np.ndarray:  # noqa: ANN001
    nb = 3 * lay.n_blocks
    a = np.zeros((rows.computed.size, lay.n_unknowns))
    a[:, nb:] = rows.a_small
    for i in np.flatnonzero(rows.block >= 0):
        a[i, 3 * rows.block[i] : 3 * rows.block[i] + 3] = rows.a_block[i]
    return a


def full_inverse(sol) -> np.ndarray:  # noqa: ANN001
    """Every column of ``M^-1`` over the unknowns, by the block solve."""
    lay, f = sol.layout, sol.factored
    u, nb, m = lay.n_unknowns, 3 * lay.n_blocks, f.S_inv.shape[0]
    out = np.zeros((u, u))
    for j in range(u):
        e = np.zeros(nb + m)
        e[j] = 1.0
        x, y = f.solve(e[:nb].reshape(-1, 3), e[nb:])
        out[:, j] = np.concatenate([x.ravel(), y[: lay.n_small]])
    return out


def thesis_pair(distribution: str) -> tuple[Any, Network]:
    """The point study's example with an exact baseline, and the same pair as a network:
    A = (0, 0, 0) and B = (L, 0, 0) known, P read by A's two circles and B's horizontal
    one, 3" resolutions read by ``distribution``."""
    ell, p = 1610.0, (800.0, 1500.0, 300.0)
    baseline = given(["L", "gamma1", "gamma2"], ["mm", "deg", "deg"], [ell, 0, 0], np.zeros((3, 3)))
    study = analyze(
        POINT,
        setup=dict(zip("XYZ", p)),
        instrument=Instrument(distribution=distribution),
        inputs=baseline,
    )
    theo = PolarInstrument("theodolite", 3.0, 3.0, distribution)
    net = Network(
        (
            Station("A", theo, (0, 0, 0, 0, 0, 0), ALL),
            Station("B", theo, (ell, 0, 0, 0, 0, np.pi), ALL),
        ),
        (Target("P", p),),
        (Observation("A", "P", "hz"), Observation("A", "P", "v"), Observation("B", "P", "hz")),
    )
    return study, net


def test_the_thesis_pair_as_a_network_gives_the_point_studys_covariance() -> None:
    """Stations A = (0, 0, 0) and B = (L, 0, 0) known (the baseline without error), one
    target read by A's two circles and B's horizontal one, 3" rectangular: the network's
    covariance of the target is the point study's ``G_m Sigma_m G_m^T``."""
    study, net = thesis_pair("rectangular")
    cov_point = np.array(study.covariance)
    sol = solve(net)
    cov_net = sol.factored.target_covariances()[0]
    assert sol.dof == 0
    np.testing.assert_allclose(cov_net, cov_point, rtol=0, atol=1e-12 * np.abs(cov_point).max())


@pytest.mark.parametrize("free", [False, True])
def test_redundancy_numbers_sum_to_the_redundancy_and_lie_in_0_1(free: bool) -> None:
    net = tracker_network(free=free)
    net = replace(net, datum=Datum("free")) if free else net
    sol = solve(net)
    rel = reliability(sol, SignificanceLevels())
    n, u = sol.n_observations, sol.layout.n_unknowns
    assert sol.constraints == (4 if free else 0)  # levelled: 3 translations, 1 rotation
    assert abs(rel.redundancy.sum() - (n - u + sol.constraints)) < 1e-9
    assert rel.redundancy.min() >= 0 and rel.redundancy.max() <= 1
    assert rel.redundancy.min() > 0.05  # every reading is checked by the others


def test_the_block_inverse_is_the_dense_inverse() -> None:
    sol = solve(tracker_network())
    q = np.linalg.inv(dense_normal(sol))
    np.testing.assert_allclose(full_inverse(sol), q, rtol=1e-9, atol=1e-9 * np.abs(q).max())


def _noisy(net: Network, seed: int) -> Network:
    rng = np.random.default_rng(seed)
    sol = solve(net)
    values = exact_readings(net) + rng.standard_normal(sol.std.size) * sol.std
    targets = tuple(
        Target(t.name, tuple(np.array(t.position) + rng.normal(0, 3, 3))) for t in net.targets
    )
    stations = tuple(
        replace(s, pose=tuple(np.array(s.pose) + np.r_[rng.normal(0, 3, 3), 0, 0, 0.002]))
        if s.fixed != ALL
        else s
        for s in net.stations
    )
    return replace(measured(net, values), targets=targets, stations=stations)


def test_the_adjustment_agrees_with_scipy_least_squares() -> None:
    """Same residuals, scipy's own trust-region solver: the same estimate to 1e-9 and the
    same ``(J^T W J)^-1`` from scipy's Jacobian at its solution."""
    net = _noisy(tracker_network(), seed=7)
    sol = solve(net)
    assert sol.converged
    lay = layout_of(net)
    values = measured_values(net)
    poses0, points0 = net.station_poses(), net.target_positions()
    nb = 3 * lay.n_blocks

    def state(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _apply(net, lay, poses0, points0, x[:nb].reshape(-1, 3), x[nb:])

    def fun(x: np.ndarray) -> np.ndarray:
        rows = linearize(net, lay, *state(x))
        v = values - rows.computed
        k = len(net.observations)
        kinds = np.array([o.kind for o in net.observations])
        v[:k][kinds != "d"] = np.angle(np.exp(1j * v[:k][kinds != "d"]))
        return v / sol.std

    def jac(x: np.ndarray) -> np.ndarray:
        return -dense_design(linearize(net, lay, *state(x)), lay) / sol.std[:, None]

    ref = least_squares(
        fun,
        np.zeros(lay.n_unknowns),
        jac=jac,
        method="trf",
        x_scale="jac",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
    )
    poses, points = state(ref.x)
    size = np.abs(points).max()  # relative to the network's size (a coordinate may be ~0)
    np.testing.assert_allclose(sol.points, points, rtol=1e-9, atol=1e-9 * size)
    np.testing.assert_allclose(sol.poses[:, :3], poses[:, :3], rtol=1e-9, atol=1e-9 * size)
    np.testing.assert_allclose(sol.poses[:, 3:], poses[:, 3:], rtol=1e-9, atol=1e-12)
    q_ref = np.linalg.inv(ref.jac.T @ ref.jac)
    np.testing.assert_allclose(full_inverse(sol), q_ref, rtol=1e-9, atol=1e-9 * np.abs(q_ref).max())


def test_the_free_network_is_the_pseudo_inverse_s_transformed_to_its_datum_points() -> None:
    """Inner constraints over T0..T4: the covariance equals ``S N^+ S^T``, the
    pseudo-inverse moved to those points by the S-transformation
    ``S = I - H (H^T E H)^-1 H^T E`` (``H`` the null directions, ``E`` the datum points)."""
    points = ("T0", "T1", "T2", "T3", "T4")
    net = replace(tracker_network(free=True), datum=Datum("free", points))
    sol = solve(net)
    n = dense_normal(sol)
    lay = sol.layout
    h = helmert_directions(net, lay, net.station_poses(), net.target_positions(), np.zeros(3))
    h = h[[0, 1, 2, 5]].T  # the four motions a levelled network cannot see
    assert np.linalg.norm(n @ h) <= 1e-8 * np.linalg.norm(n) * np.linalg.norm(h)
    e = np.zeros(lay.n_unknowns)
    names = lay.unknown_names(net)
    for i, name in enumerate(names):
        e[i] = name.split(".")[0] in points
    s = np.eye(lay.n_unknowns) - h @ np.linalg.solve(h.T @ (e[:, None] * h), h.T * e)
    q_s = s @ np.linalg.pinv(n, rcond=1e-13, hermitian=True) @ s.T
    np.testing.assert_allclose(full_inverse(sol), q_s, rtol=1e-8, atol=1e-8 * np.abs(q_s).max())


def test_the_polar_jacobian_is_the_finite_difference_one() -> None:
    fn = polar_function()
    station = np.array([[100.0, -50.0, 20.0, 0.01, -0.02, 0.7]])
    target = np.array([[2500.0, 1800.0, 400.0]])
    m, js, jp = evaluate_rows(fn, station, target)
    for arg, jac in ((0, js[0].T), (1, jp[0].T)):
        base = [station[0], target[0]][arg]
        h = 1e-6 * np.maximum(np.abs(base), 1.0)
        for c in range(base.size):
            up, dn = base.copy(), base.copy()
            up[c] += h[c]
            dn[c] -= h[c]
            args_up = [station, target]
            args_dn = [station, target]
            args_up[arg], args_dn[arg] = up[None], dn[None]
            fd = (evaluate_rows(fn, *args_up)[0][0] - evaluate_rows(fn, *args_dn)[0][0]) / (
                2 * h[c]
            )
            np.testing.assert_allclose(jac[:, c], fd, rtol=1e-6, atol=1e-6 * np.abs(jac).max())


def test_exact_readings_give_the_geometry_back() -> None:
    """Round trip: the exact readings of a layout, adjusted from perturbed approximations,
    give the layout (every residual zero)."""
    net = tracker_network()
    exact = measured(net, exact_readings(net))
    rng = np.random.default_rng(3)
    start = replace(
        exact,
        targets=tuple(
            Target(t.name, tuple(np.array(t.position) + rng.normal(0, 20, 3))) for t in net.targets
        ),
    )
    sol = solve(start)
    np.testing.assert_allclose(sol.points, net.target_positions(), atol=1e-8)
    np.testing.assert_allclose(sol.poses, net.station_poses(), atol=1e-8)


def test_a_station_that_sees_a_target_alone_with_angles_is_refused() -> None:
    theo = PolarInstrument("theodolite")
    net = Network(
        (
            Station("A", theo, (0, 0, 0, 0, 0, 0), ALL),
            Station("B", theo, (2000, 0, 0, 0, 0, 0), ALL),
        ),
        (Target("P", (800, 1500, 300)), Target("Q", (900, 1600, 0))),
        (
            Observation("A", "P", "hz"),
            Observation("A", "P", "v"),
            Observation("B", "P", "hz"),
            Observation("A", "Q", "hz"),
            Observation("A", "Q", "v"),
        ),
    )
    with pytest.raises(InvalidInput, match=r"\['Q'\] are seen by fewer instruments"):
        solve(net)


def test_a_free_network_without_a_datum_names_its_defect() -> None:
    net = tracker_network(free=True)  # datum 'fixed', but nothing is fixed
    with pytest.raises(InvalidInput) as info:
        solve(net)
    assert info.value.field == "datum"
    assert "rank defect of 4" in info.value.rule
    for motion in (
        "translation along x",
        "translation along y",
        "translation along z",
        "rotation about z",
    ):
        assert motion in info.value.rule


@pytest.mark.parametrize("distribution", ["rectangular", "quantization", "normal"])
def test_the_thesis_pairs_worst_case_is_the_point_studys(distribution: str) -> None:
    """The resolution semantics carry over: the network's worst case of the target (each
    reading's bound by its distribution, summed through the estimator) is the point study's
    exact worst case with the same instrument and an exact baseline."""
    study, net = thesis_pair(distribution)
    expected = [e.worst_case for e in study.estimates]
    sol = solve(net)
    worst = worst_cases(sol, bounds(net, sol.rows, sol.std))[0]
    np.testing.assert_allclose(worst, expected, rtol=1e-10)


def _with_control(net: Network, std_mm: float) -> Network:
    """No station fixed; T0, T2, T4 control points known to ``std_mm``."""
    stations = tuple(replace(s, fixed=frozenset({"omega", "phi"})) for s in net.stations)
    targets = tuple(
        replace(t, std_mm=std_mm) if t.name in ("T0", "T2", "T4") else t for t in net.targets
    )
    return replace(net, stations=stations, targets=targets)


def test_a_hierarchical_datum_tends_to_the_fixed_one_as_its_points_harden() -> None:
    """Stochastic control points (JAG3D's hierarchical datum): with a tiny std the
    covariance of the other targets is that of the same points fixed; with a realistic one
    it is larger; the redundancy counts the control coordinates as observations."""
    base = tracker_network(bars=False)
    hard = solve(_with_control(base, 1e-7))
    fixed = replace(
        base,
        stations=tuple(replace(s, fixed=frozenset({"omega", "phi"})) for s in base.stations),
        targets=tuple(replace(t, fixed=t.name in ("T0", "T2", "T4")) for t in base.targets),
    )
    ref = solve(fixed)
    others = [i for i, t in enumerate(base.targets) if t.name not in ("T0", "T2", "T4")]
    cov_hard = hard.factored.target_covariances()[hard.layout.block[others]]
    cov_ref = ref.factored.target_covariances()[ref.layout.block[others]]
    np.testing.assert_allclose(cov_hard, cov_ref, rtol=1e-5, atol=1e-9)
    soft = solve(_with_control(base, 0.05))
    cov_soft = soft.factored.target_covariances()[soft.layout.block[others]]
    assert np.all(np.einsum("nii->n", cov_soft) > np.einsum("nii->n", cov_ref))
    rel = reliability(soft, SignificanceLevels())
    assert soft.n_observations == len(base.observations) + 9
    assert abs(rel.redundancy.sum() - soft.dof) < 1e-9


def test_a_control_point_that_moved_has_the_largest_w_test() -> None:
    """Control point T2 was knocked 0.5 mm along x since it was surveyed (its std 0.02 mm):
    its X coordinate has the largest |w|, not any reading."""
    net = _with_control(tracker_network(n_targets=10, seed=3, bars=False), 0.02)
    rows = linearize(net, layout_of(net), net.station_poses(), net.target_positions())
    std = solve(net).std
    rng = np.random.default_rng(4)
    values = rows.computed + rng.standard_normal(std.size) * std
    n = len(net.observations)
    targets = list(net.targets)
    for j, t in enumerate(net.control_targets()):
        shift = np.array([0.5, 0.0, 0.0]) if net.targets[t].name == "T2" else 0.0
        targets[t] = replace(targets[t], position=tuple(values[n + 3 * j : n + 3 * j + 3] + shift))
    measured_net = replace(measured(net, values[:n]), targets=tuple(targets))
    sol = solve(measured_net)
    rel = reliability(sol, SignificanceLevels())
    worst = int(np.argmax(np.abs(rel.w)))
    assert worst == n + 3 * [net.targets[t].name for t in net.control_targets()].index("T2")


def test_a_trackers_own_additive_constant_and_scale_are_found() -> None:
    """Readings from a tracker whose distance meter adds 0.05 mm and reads 20 ppm long (the
    three stations one instrument, moved), two scale bars: the network estimates both
    within three standard deviations, and without them its variance factor is off."""
    from caldoe.optim.networks.study import run

    tracker = {
        "kind": "laser_tracker",
        "transverse_mpe": {"a_mm": 0.015, "b_ppm": 6.0},
        "distance": {"a_mm": 0.010, "b_ppm": 0.3},
        "mpe_reading": "typical_half",
        "distance_reading": "typical_half",
    }
    net = tracker_network(n_targets=30, seed=5)
    net = replace(
        net,
        scale_bars=net.scale_bars
        + (replace(net.scale_bars[0], name="B2", target_a="T2", target_b="T3"),),
    )
    exact = exact_readings(net)
    kinds = [o.kind for o in net.observations]
    biased = exact.copy()
    for i, kind in enumerate(kinds):
        if kind == "d":
            biased[i] = exact[i] * (1 + 20e-6) + 0.05
    std = solve(net).std
    values = biased + np.random.default_rng(2).standard_normal(exact.size) * std
    n = len(net.observations)
    request = {
        "study": "network",
        "mode": "adjustment",
        "snooping": False,
        "instruments": {"AT": {**tracker, "calibrate": ["additive_constant", "scale"]}},
        "stations": [
            {
                "name": s.name,
                "instrument": "AT",
                "X": s.pose[0],
                "Y": s.pose[1],
                "Z": s.pose[2],
                "kappa": float(np.degrees(s.pose[5])),
                "fixed": s.name == "S1",
            }
            for s in net.stations
        ],
        "targets": [
            {"name": t.name, "X": t.position[0], "Y": t.position[1], "Z": t.position[2]}
            for t in net.targets
        ],
        "observations": [
            {
                "station": o.station,
                "target": o.target,
                "kind": o.kind,
                "value": float(np.degrees(values[i])) if o.kind != "d" else float(values[i]),
            }
            for i, o in enumerate(net.observations)
        ],
        "scale_bars": [
            {
                "name": b.name,
                "target_a": b.target_a,
                "target_b": b.target_b,
                "std_mm": b.std_mm,
                "length_mm": float(values[n + j]),
            }
            for j, b in enumerate(net.scale_bars)
        ],
    }
    answer = run(request)
    found = {p["parameter"]: p for p in answer["instrument_parameters"]}
    assert abs(found["additive_constant"]["value"] - 0.05) < 3 * found["additive_constant"]["sigma"]
    assert abs(found["scale"]["value"] - 20.0) < 3 * found["scale"]["sigma"]
    assert found["scale"]["sigma"] < 10.0  # the bars give the scale
    assert answer["global_test"]["passed"]
    request["instruments"]["AT"]["calibrate"] = []
    assert not run(request)["global_test"]["passed"]


def test_a_calibrated_scale_without_a_length_standard_is_a_named_defect() -> None:
    """With the tracker's scale estimated and no scale bar, nothing fixes the network's
    scale: the refusal names it."""
    net = tracker_network(bars=False)
    stations = tuple(
        replace(s, instrument=replace(s.instrument, calibrate=("scale",)), instrument_key="AT")
        for s in net.stations
    )
    with pytest.raises(InvalidInput) as info:
        solve(replace(net, stations=stations))
    assert info.value.field == "datum" and "'scale'" in info.value.rule


def test_the_full_covariance_is_the_dense_inverses_target_part() -> None:
    """full_covariance: the joint covariance of every target (the bar's ends included),
    against the dense inverse of the normal matrix, rows picked by name."""
    from caldoe.optim.networks.study import full_covariance

    sol = solve(tracker_network())
    out = full_covariance(sol)
    q = np.linalg.inv(dense_normal(sol))
    names = sol.layout.unknown_names(sol.net)
    index = [
        names.index(n.replace(".X", ".x").replace(".Y", ".y").replace(".Z", ".z"))
        for n in out["names"]
    ]
    expected = q[np.ix_(index, index)]
    np.testing.assert_allclose(
        out["matrix_mm2"], expected, rtol=1e-9, atol=1e-9 * abs(expected).max()
    )
