"""Finer datums (issue 41 item 5): a free network's constraints per point and axis group
against the pseudo-inverse S-transformed to those coordinates, and a station fixed in
position with its orientation kappa left free."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from caldoe.optim.errors import InvalidInput
from caldoe.optim.networks.adjustment import solve
from caldoe.optim.networks.covariance import joint_covariance
from caldoe.optim.networks.datum import helmert_directions, null_motions
from caldoe.optim.networks.model import Datum, Station
from tests.optim.networks.nets import exact_readings, measured, tracker_network


def _dense(sol):
    rows, lay = sol.rows, sol.layout
    nb = lay.n_blocks
    a = np.zeros((rows.a_small.shape[0], 3 * nb + lay.n_small))
    a[:, 3 * nb :] = rows.a_small
    for i, b in enumerate(rows.block):
        if b >= 0:
            a[i, 3 * b : 3 * b + 3] = rows.a_block[i]
    return a


def _s_transformed(sol, weights: np.ndarray) -> np.ndarray:
    """S Q+ S^T with S = I - G (G^T W G)^-1 G^T W: the minimum-norm covariance moved to the
    datum whose coordinates ``weights`` (W's diagonal) selects (Baarda's S-transformation)."""
    a = _dense(sol)
    n = a.T @ (a / sol.std[:, None] ** 2)
    lay, net = sol.layout, sol.net
    centre = sol.points.mean(axis=0)
    g_all = helmert_directions(net, lay, sol.poses, sol.points, centre)
    g = g_all[null_motions(sol.rows, lay, sol.std, g_all)].T
    w = np.diag(weights)
    s = np.eye(n.shape[0]) - g @ np.linalg.solve(g.T @ w @ g, g.T @ w)
    return s @ np.linalg.pinv(n, rcond=1e-12, hermitian=True) @ s.T


@pytest.mark.parametrize(
    "axes",
    [
        {"T0": "xy", "T1": "xy", "T2": "z", "T3": "z", "T4": "xyz"},
        {"T0": "xyz", "T1": "xy", "T2": "xy", "T3": "z", "T4": "z", "T5": "z"},
    ],
    ids=["xy-z-one-xyz", "mixed"],
)
def test_axis_groups_give_the_s_transformed_covariance(axes: dict[str, str]) -> None:
    net = tracker_network(n_targets=7, seed=5, free=True)
    datum = Datum("free", tuple(axes), tuple(sorted(axes.items())))
    net = replace(measured(net, exact_readings(net) + 1e-9), datum=datum)
    sol = solve(net)
    lay = sol.layout
    weights = np.zeros(lay.n_unknowns)
    for name, group in axes.items():
        t = net.target_index()[name]
        first = 3 * lay.block[t] if lay.block[t] >= 0 else 3 * lay.n_blocks + lay.target_cols[t]
        for c in {"xyz": (0, 1, 2), "xy": (0, 1), "z": (2,)}[group]:
            weights[first + c] = 1.0
    want = _s_transformed(sol, weights)
    names = lay.unknown_names(net)
    order = {n.lower(): k for k, n in enumerate(names)}
    out = joint_covariance(sol, "targets")
    pick = [order[n.lower()] for n in out["names"]]
    assert np.allclose(out["matrix"], want[np.ix_(pick, pick)], rtol=1e-7, atol=1e-12)
    # the datum's own coordinates: their minimum-trace sum is what the S-transform gives
    assert np.allclose(np.diag(out["matrix"]), np.diag(want)[pick], rtol=1e-7)


def test_axes_that_leave_a_motion_free_are_refused() -> None:
    net = tracker_network(n_targets=7, seed=5, free=True)
    axes = {f"T{i}": "z" for i in range(4)}  # heights only: nothing fixes the plan
    net = replace(
        measured(net, exact_readings(net)), datum=Datum("free", tuple(axes), tuple(axes.items()))
    )
    with pytest.raises(InvalidInput) as exc:
        solve(net)
    assert exc.value.field == "datum.axes" and "translation along x" in exc.value.rule


def test_a_station_over_a_known_mark_with_its_orientation_free() -> None:
    """S1 stands over a known mark (X, Y, Z fixed) and is levelled; its circle's zero kappa
    is unknown: the network orients it, and exact readings give the geometry back."""
    net = tracker_network(n_targets=6, seed=3)
    s1 = net.stations[0]
    over_mark = Station(s1.name, s1.instrument, s1.pose, frozenset({"X", "Y", "Z", "omega", "phi"}))
    # a second known: S2's pose, so the orientation is tied to the lab
    net = replace(net, stations=(over_mark, *net.stations[1:]))
    s2 = net.stations[1]
    net = replace(
        net,
        stations=(
            over_mark,
            replace(s2, fixed=frozenset(s2.fixed | {"X", "Y", "Z", "kappa"})),
            net.stations[2],
        ),
    )
    start = replace(
        net,
        stations=tuple(
            replace(s, pose=(*s.pose[:5], s.pose[5] + (0.01 if s.name == "S1" else 0.0)))
            for s in net.stations
        ),
    )
    sol = solve(measured(start, exact_readings(net)))
    assert sol.converged
    assert "S1.kappa" in sol.layout.unknown_names(sol.net)
    assert sol.poses[0, 5] == pytest.approx(net.stations[0].pose[5], abs=1e-9)
    assert np.allclose(sol.points, net.target_positions(), atol=1e-7)
