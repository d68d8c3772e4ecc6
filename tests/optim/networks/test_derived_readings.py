"""The horizontal distance and the height difference a total station displays (issue 41
item 4): their model and AD Jacobian against finite differences, their standard deviation
propagated from V and D, a network of hz, hd and dz readings adjusted exactly from
hand-computed values, and their CSV columns."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from caldoe.optim.networks.layout import layout_of, linearize, standard_deviations
from caldoe.optim.networks.model import Observation
from caldoe.optim.networks.observations_csv import read_csv
from caldoe.optim.networks.study import run
from tests.optim.networks.nets import TOTAL_STATION, tracker_network


def _net():
    net = tracker_network(n_targets=4, seed=8, bars=False)
    obs = tuple(
        Observation(o.station, o.target, {"v": "dz", "d": "hd"}.get(o.kind, o.kind))
        for o in net.observations
    )
    return replace(net, observations=obs)


def test_hd_and_dz_are_d_sin_v_and_d_cos_v_with_their_derivatives() -> None:
    net = _net()
    lay = layout_of(net)
    poses, points = net.station_poses(), net.target_positions()
    rows = linearize(net, lay, poses, points)
    for i, o in enumerate(net.observations):
        s = net.station_index()[o.station]
        d = points[net.target_index()[o.target]] - poses[s, :3]
        k = poses[s, 5]
        local = np.array(
            [
                math.cos(k) * d[0] + math.sin(k) * d[1],
                -math.sin(k) * d[0] + math.cos(k) * d[1],
                d[2],
            ]
        )
        want = {"hd": math.hypot(local[0], local[1]), "dz": local[2]}.get(o.kind)
        if want is not None:
            assert rows.computed[i] == pytest.approx(want, abs=1e-9)
    # the target columns' derivatives against central differences
    h = 1e-4
    t = 2
    b = lay.block[t]
    for c in range(3):
        up, down = points.copy(), points.copy()
        up[t, c] += h
        down[t, c] -= h
        fd = (
            linearize(net, lay, poses, up).computed - linearize(net, lay, poses, down).computed
        ) / (2 * h)
        mine = np.where(rows.block == b, rows.a_block[:, c], 0.0)
        assert np.allclose(mine, fd, atol=1e-7), c


def test_their_standard_deviations_propagate_v_and_d() -> None:
    net = _net()
    rows = linearize(net, layout_of(net), net.station_poses(), net.target_positions())
    std = standard_deviations(net, rows)
    inst = net.stations[0].instrument
    for i, o in enumerate(net.observations):
        if o.kind in ("hd", "dz"):
            r, z = rows.range_mm[i : i + 1], rows.zenith[i : i + 1]
            u_v, u_d = inst.standard("v", r, z)[0], inst.standard("d", r, z)[0]
            a, c = (
                (math.sin(z[0]), math.cos(z[0]))
                if o.kind == "hd"
                else (math.cos(z[0]), math.sin(z[0]))
            )
            assert std[i] == pytest.approx(math.hypot(a * u_d, r[0] * c * u_v), rel=1e-12)


STATIONS = {"S1": (0.0, 0.0, 0.0, 0.0), "S2": (6000.0, 500.0, 200.0, 90.0)}  # x, y, z, kappa
POINTS = {"A": (3000.0, 2500.0, 400.0), "B": (2000.0, -3000.0, -150.0), "C": (5000.0, 4000.0, 0.0)}


def _by_hand(s: str, p: str) -> dict[str, float]:
    sx, sy, sz, kappa = STATIONS[s]
    px, py, pz = POINTS[p]
    k = math.radians(kappa)
    dx, dy, dz = px - sx, py - sy, pz - sz
    ex, ey = math.cos(k) * dx + math.sin(k) * dy, -math.sin(k) * dx + math.cos(k) * dy
    return {"hz": math.degrees(math.atan2(-ey, ex)) % 360.0, "hd": math.hypot(dx, dy), "dz": dz}


def test_a_network_of_hz_hd_dz_adjusts_exactly_from_perfect_readings() -> None:
    request = {
        "mode": "adjustment",
        "instruments": {"TS": TOTAL_STATION},
        "stations": [
            {"name": s, "instrument": "TS", "X": x, "Y": y, "Z": z, "kappa": k, "fixed": True}
            for s, (x, y, z, k) in STATIONS.items()
        ],
        "targets": [
            {"name": p, "X": x + 30, "Y": y - 20, "Z": z + 50} for p, (x, y, z) in POINTS.items()
        ],
        "observations": [
            {"station": s, "target": p, "kind": kind, "value": value}
            for s in STATIONS
            for p in POINTS
            for kind, value in _by_hand(s, p).items()
        ],
        "snooping": False,
    }
    out = run(request)
    got = {t["name"]: (t["X"], t["Y"], t["Z"]) for t in out["targets"]}
    for p, xyz in POINTS.items():
        assert got[p] == pytest.approx(xyz, abs=1e-6), p
    kinds = {o["kind"]: o for o in out["observations"]}
    assert kinds["hd"]["unit"] == "mm" and kinds["dz"]["error_unit"] == "mm"


def test_the_csv_reads_hd_and_dz_columns() -> None:
    text = "station,target,face,hz_deg,hd_m,dz_mm\nS1,A,1,10,3.5,-20\nS1,A,2,190,3.5002,-20.4\n"
    obs = read_csv(text).observations
    got = {o.kind: o.value for o in obs}
    assert got["hd"] == pytest.approx(3500.1) and got["dz"] == pytest.approx(-20.2)
    assert [o.repeats for o in obs if o.kind != "hz"] == [2, 2]
